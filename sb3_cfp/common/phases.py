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

:class:`PhaseState` is where a run stands (saved with the model); :class:`PhaseDriver` runs the pending pre-online
phases. Every way in -- ``pretrain()`` / ``pretrain_bc()``, ``reset_critic_and_warmup()``, the ``OfflinePhase`` /
``ResetCriticAndWarmup`` callbacks of ``learn()``, RL Zoo's ``ZooPhases`` and the experiments runner -- goes
through :meth:`FlowOffPolicyAlgorithm.run_phases <sb3_cfp.common.base.FlowOffPolicyAlgorithm.run_phases>` to
:meth:`PhaseDriver.run`; checkpoints inside a phase are taken by the
:class:`~sb3_cfp.common.callbacks.Checkpoint` callback that observes it.
"""

from __future__ import annotations

import dataclasses
import enum
import time
from typing import Any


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

    def updates(self, phase: Phase | None = None) -> int:
        """Updates done in ``phase`` (default: the current phase); 0 online, whose updates SB3 counts (``_n_updates``).

        :param phase: a phase, or None for the current one
        """
        phase = self.phase if phase is None else phase
        if phase is Phase.OFFLINE:
            return self.offline_updates
        return self.warmup_updates if phase is Phase.WARMUP else 0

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

    def reopen_offline(self) -> None:
        """Make the offline phase current again after it ended, before anything after it ran (see
        :meth:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm.extend_offline`).

        :raises RuntimeError: once the warm-up has started (a fresh critic or a warm-up update)
        """
        if self.warmup_updates or self.critic_reset:
            raise RuntimeError(
                f"the warm-up has started ({self.warmup_updates} updates, fresh critic: {self.critic_reset}): the "
                "offline phase cannot be extended any more"
            )
        self.phase = Phase.OFFLINE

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


PHASE_ORDER: tuple[Phase, ...] = (Phase.OFFLINE, Phase.WARMUP, Phase.ONLINE)
"""The phases in the order a run goes through them (O2O skips the warm-up)."""


class PhaseDriver:
    """Runs the pending pre-online phases of a model: the one place that knows their order, how many updates each
    has done and has left, where the CFP warm-up starts (its fresh critic) and when a phase ends.

    Updates run in slices of ``phase_log_interval`` (the logger is dumped after each); PhaseCallbacks see every
    update and the end of each phase (:func:`~sb3_cfp.common.callbacks.notify_update`,
    :meth:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm._notify_phase_end`), which is where checkpoints are taken
    (:class:`~sb3_cfp.common.callbacks.Checkpoint`). A callback returning False stops the run.

    :param model: a :class:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm`
    """

    def __init__(self, model: Any) -> None:
        self.model = model

    @property
    def state(self) -> PhaseState:
        """The model's phase state."""
        return self.model.phase_state

    def planned(self, phase: Phase) -> int:
        """Updates ``phase`` runs in all (0 online: the online phase is measured in env steps).

        :param phase: a phase
        """
        if phase is Phase.OFFLINE:
            return int(self.model.offline_steps)
        return int(self.model.warmup_steps) if phase is Phase.WARMUP else 0

    def remaining(self, phase: Phase | None = None) -> int:
        """Updates ``phase`` (default: the current one) has left.

        :param phase: a phase, or None for the current one
        """
        phase = self.state.phase if phase is None else phase
        return max(self.planned(phase) - self.state.updates(phase), 0)

    def progress_remaining(self) -> float | None:
        """``progress_remaining`` of the learning-rate schedule inside the current pre-online phase (1 -> 0); None
        online, where SB3's own applies."""
        phase = self.state.phase
        if phase is Phase.ONLINE:
            return None
        return 1.0 - self.state.updates() / max(self.planned(phase), 1)

    def advance(self) -> None:
        """Move on if the current phase has run all its updates (the warm-up also needs its fresh critic)."""
        model = self.model
        self.state.advance(model.paradigm, model.offline_steps, model.warmup_steps)

    def run(self, until: Phase = Phase.ONLINE, steps: int | None = None, progress_bar: bool | None = None) -> None:
        """Run the pending phases that come before ``until``, at most ``steps`` updates in all.

        A warm-up starts with a fresh critic (once: a resumed warm-up keeps its critic). A phase that has run all its
        updates ends (its PhaseCallbacks are told); one that has not (``steps`` spent, or a callback stopped the
        run) stays current, and a later call continues it.

        :param until: the first phase not to run ('warmup': the offline phase only; 'online': every pending one)
        :param steps: the most updates to run now (None: all that remain)
        :param progress_bar: show a progress bar per phase (default: when ``verbose >= 1``)
        """
        model = self.model
        budget = steps
        while PHASE_ORDER.index(self.state.phase) < PHASE_ORDER.index(until) and not model._stop_requested:
            phase = self.state.phase
            if phase is Phase.WARMUP and not self.state.critic_reset:
                model.policy.reset_critic()
                model._create_aliases()
                self.state.critic_reset = True
            count = self.remaining() if budget is None else min(budget, self.remaining())
            done = self._run_updates(phase, count, progress_bar)
            self.advance()
            if self.state.phase is phase:
                break
            if not model._notify_phase_end(phase):
                model._stop_requested = True
            if budget is not None:
                budget -= done
                if budget <= 0:
                    break

    def _run_updates(self, phase: Phase, count: int, progress_bar: bool | None) -> int:
        """``count`` updates of ``phase`` in slices of ``phase_log_interval``, logged after each; returns how many ran
        (fewer when a callback stops the run)."""
        from sb3_cfp.common.progress import phase_banner, phase_bar

        model = self.model
        if count > 0:
            model.ensure_offline_data()
            model._ensure_logger()
            phase_banner(model, str(phase), count)
        bar = phase_bar(model, str(phase), count, progress_bar)
        start, done = time.time(), 0
        interval = model.phase_log_interval
        while done < count and not model._stop_requested:
            size = min(count - done, interval - self.state.updates() % interval)
            infos = model._update(size, model.batch_size)
            size = len(next(iter(infos.values()), []))
            model._record(str(phase), infos)
            done += size
            if bar is not None:
                bar.update(size)
            model.logger.record(f"{phase}/updates", self.state.updates())
            model.logger.record(f"{phase}/updates_per_second", done / max(time.time() - start, 1e-9))
            model.logger.record(f"{phase}/learning_rate", model.policy.actor_optimizer.param_groups[0]["lr"])
            model.logger.record("time/phase", str(phase))
            model.logger.dump(step=model._n_updates)
        if bar is not None:
            bar.close()
        return done
