"""The phases of a run and the losses each one trains: the paradigm is a property of this schedule.

==========  ============================================  ==============================================
phase       conventional O2O (``paradigm = "o2o"``)       Critic-Free Pretraining (``paradigm = "cfp"``)
==========  ============================================  ==============================================
offline     actor + critic on D (``pretrain()``)          the actor's offline loss only, no critic
                                                          (``pretrain_bc()``)
warm-up     --                                            fresh critic; actor + critic on D only
                                                          (``reset_critic_and_warmup()``)
online      actor + critic on B = D + online data         same
==========  ============================================  ==============================================

(the two algorithm boxes of the paper's section "Efficient online fine-tuning via CFP": Traditional O2O and CFP).
"""

from __future__ import annotations

import dataclasses
import enum


class Phase(str, enum.Enum):
    """The phase the next training call of a model runs. Compares equal to its value (``phase == "warmup"``)."""

    OFFLINE = "offline"
    WARMUP = "warmup"
    ONLINE = "online"

    def __str__(self) -> str:
        return self.value


@dataclasses.dataclass(frozen=True)
class PhaseLosses:
    """What one phase trains.

    :param critic: train the critic (TD loss, target update)
    :param q_loss: include the actor's Q-loss term
    :param source: where batches come from: 'offline' (D only) or 'all' (D plus the online data)
    """

    critic: bool
    q_loss: bool
    source: str


def phase_losses(paradigm: str, phase: Phase, warmup_q_loss: bool = True) -> PhaseLosses:
    """The losses that are on in ``phase`` under ``paradigm`` (the table of the module docstring).

    :param paradigm: 'o2o' or 'cfp'
    :param phase: the phase
    :param warmup_q_loss: CFP warm-up: keep the actor's Q-loss (False: the paper's ablation without it)
    :raises ValueError: for a warm-up under O2O, which has none
    """
    if phase is Phase.ONLINE:
        return PhaseLosses(critic=True, q_loss=True, source="all")
    if phase is Phase.OFFLINE:
        o2o = paradigm == "o2o"
        return PhaseLosses(critic=o2o, q_loss=o2o, source="offline")
    if paradigm != "cfp":
        raise ValueError("conventional O2O has no warm-up phase")
    return PhaseLosses(critic=True, q_loss=warmup_q_loss, source="offline")


def first_phase(paradigm: str, offline_steps: int) -> Phase:
    """The phase a new model starts in: offline, unless ``offline_steps == 0``.

    :param paradigm: 'o2o' or 'cfp'
    :param offline_steps: offline updates to run
    """
    if offline_steps > 0:
        return Phase.OFFLINE
    return Phase.WARMUP if paradigm == "cfp" else Phase.ONLINE


@dataclasses.dataclass
class PhaseState:
    """Where a run stands, saved with the model: the current phase and the updates done in each pre-online phase.

    :param phase: the phase the next training call runs
    :param offline_updates: offline updates done
    :param warmup_updates: CFP warm-up updates done
    :param critic_reset: CFP: the fresh critic of the warm-up has been created
    """

    phase: Phase
    offline_updates: int = 0
    warmup_updates: int = 0
    critic_reset: bool = False

    def count(self, updates: int) -> None:
        """Add ``updates`` to the counter of the current pre-online phase (online updates are SB3's ``_n_updates``).

        :param updates: number of updates just done
        """
        if self.phase is Phase.OFFLINE:
            self.offline_updates += updates
        elif self.phase is Phase.WARMUP:
            self.warmup_updates += updates

    def skip_offline(self) -> None:
        """End the offline phase early (a CFP warm-up started by hand)."""
        if self.phase is Phase.OFFLINE:
            self.phase = Phase.WARMUP

    def advance(self, paradigm: str, offline_steps: int, warmup_steps: int) -> None:
        """Move on once a phase has run all its updates (the CFP warm-up also needs its fresh critic).

        :param paradigm: 'o2o' or 'cfp'
        :param offline_steps: updates of the offline phase
        :param warmup_steps: updates of the CFP warm-up
        """
        if self.phase is Phase.OFFLINE and self.offline_updates >= offline_steps:
            self.phase = Phase.WARMUP if paradigm == "cfp" else Phase.ONLINE
        if self.phase is Phase.WARMUP and self.critic_reset and self.warmup_updates >= warmup_steps:
            self.phase = Phase.ONLINE
