"""SB3 callbacks that run the pre-online phases inside ``learn()`` (the only call RL Zoo makes).

``learn()`` inserts them automatically; list them yourself (e.g. in an RL Zoo YAML ``callback:`` entry) to
change their settings. Both are idempotent: a phase that has already run is not run again, and a phase
interrupted by a checkpoint resumes where it stopped.
"""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.type_aliases import MaybeCallback


class OfflinePhase(BaseCallback):
    """Run what remains of the offline phase at the start of training (``pretrain()`` / ``pretrain_bc()``).

    :param progress_bar: show a progress bar (default: when the model's ``verbose >= 1``)
    :param verbose: callback verbosity
    """

    def __init__(self, progress_bar: bool | None = None, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.progress_bar = progress_bar

    def _on_training_start(self) -> None:
        if self.model.phase == "offline":
            self.model.pretrain(progress_bar=self.progress_bar)

    def _on_step(self) -> bool:
        return True


class ResetCriticAndWarmup(BaseCallback):
    """CFP: re-create the critic from scratch and calibrate it with a short warm-up on the offline data.

    At training start (after the offline phase), the critic, its target and the critic optimiser are re-created
    from a fresh initialisation; the actor and its optimiser are kept. Then ``warmup_steps`` normal actor + critic
    updates run on the offline data only, and online learning takes over (the CFP algorithm box of the paper).

    :param warmup_steps: warm-up updates (default: the model's ``warmup_steps``); 0 goes straight online
    :param q_loss: keep the actor's Q-loss during warm-up (default: the model's ``warmup_q_loss``); False is the
        paper's ablation "Should we allow the fresh critic to guide actor?"
    :param progress_bar: show a progress bar (default: when the model's ``verbose >= 1``)
    :param verbose: callback verbosity
    """

    def __init__(
        self,
        warmup_steps: int | None = None,
        q_loss: bool | None = None,
        progress_bar: bool | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.warmup_steps = warmup_steps
        self.q_loss = q_loss
        self.progress_bar = progress_bar

    def _on_training_start(self) -> None:
        if self.model.phase == "offline":
            self.model.pretrain(progress_bar=self.progress_bar)
        if self.model.phase == "warmup":
            self.model.reset_critic_and_warmup(self.warmup_steps, self.q_loss, progress_bar=self.progress_bar)

    def _on_step(self) -> bool:
        return True


def reset_critic_and_warmup(
    warmup_steps: int | None = None, q_loss: bool | None = None, progress_bar: bool | None = None
) -> ResetCriticAndWarmup:
    """The CFP warm-up callback (see :class:`ResetCriticAndWarmup`).

    :param warmup_steps: warm-up updates (default: the model's)
    :param q_loss: keep the actor's Q-loss during warm-up (default: the model's)
    :param progress_bar: show a progress bar
    """
    return ResetCriticAndWarmup(warmup_steps=warmup_steps, q_loss=q_loss, progress_bar=progress_bar)


def with_phase_callbacks(callback: MaybeCallback, paradigm: str, progress_bar: bool | None = None) -> CallbackList:
    """The callbacks of ``learn()``: the phase runners first, then the user's callbacks.

    An :class:`OfflinePhase` or :class:`ResetCriticAndWarmup` among ``callback`` replaces the default one (and keeps
    its settings); CFP gets a :class:`ResetCriticAndWarmup`, O2O none.

    :param callback: the user's callback(s), as ``learn()`` takes them
    :param paradigm: 'o2o' or 'cfp'
    :param progress_bar: progress bars of the default phase runners
    :raises TypeError: for anything that is not a callback or a list of callbacks
    """
    user: list[BaseCallback] = []
    if isinstance(callback, CallbackList):
        user = list(callback.callbacks)
    elif isinstance(callback, list):
        user = list(callback)
    elif isinstance(callback, BaseCallback):
        user = [callback]
    elif callback is not None:
        raise TypeError(f"callback must be a BaseCallback or a list of them, got {type(callback).__name__}")
    offline = next((c for c in user if isinstance(c, OfflinePhase)), None) or OfflinePhase(progress_bar)
    phases: list[BaseCallback] = [offline]
    if paradigm == "cfp":
        warmup = next((c for c in user if isinstance(c, ResetCriticAndWarmup)), None)
        phases.append(warmup or ResetCriticAndWarmup(progress_bar=progress_bar))
    return CallbackList(phases + [c for c in user if c not in phases])
