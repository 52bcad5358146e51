"""Callbacks the RL Zoo CLI adds to runs of the flow algorithms (see :mod:`sb3_cfp.zoo.exp_manager`).

- :class:`ZooPhases` runs the pending offline and CFP warm-up phases, as the default
  :class:`~sb3_cfp.common.callbacks.OfflinePhase` does, but in slices of ``save_freq`` updates with a checkpoint
  after each slice, and evaluates once when they are over (online step 0). SB3's ``CheckpointCallback`` and
  ``EvalCallback`` only fire on env steps, so without it a run interrupted in the offline or warm-up phase could
  only resume from its final model.
- :class:`CSVLoggerCallback` adds a ``progress.csv`` output to the model's logger, so the run directory holds the
  logs of every phase (``offline/*``, ``warmup/*``, ``train/*``, ``eval/*``).
"""

from __future__ import annotations

import os

from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.logger import CSVOutputFormat

from sb3_cfp.common.base import FlowOffPolicyAlgorithm
from sb3_cfp.common.callbacks import OfflinePhase

PHASE_CHECKPOINT_TEMPLATE = "{prefix}_{phase}_{updates}_updates.zip"
"""Name of a checkpoint saved during the offline / warm-up phase. It does not match RL Zoo's online pattern
``rl_model_<n>_steps.zip`` (``enjoy --load-last-checkpoint``), whose step counts are env steps."""


def phase_checkpoint_name(phase: str, updates: int, prefix: str = "rl_model") -> str:
    """File name of a phase checkpoint, e.g. ``rl_model_offline_200000_updates.zip``.

    :param phase: 'offline' or 'warmup'
    :param updates: updates done in that phase when it was saved
    :param prefix: the checkpoint prefix (RL Zoo uses 'rl_model')
    """
    return PHASE_CHECKPOINT_TEMPLATE.format(prefix=prefix, phase=phase, updates=updates)


class ZooPhases(OfflinePhase):
    """Run the pending offline and warm-up phases with periodic checkpoints, then evaluate once.

    It replaces the model's default :class:`~sb3_cfp.common.callbacks.OfflinePhase` (``learn()`` uses an
    ``OfflinePhase`` instance found among its callbacks). Nothing runs twice: a model saved mid-phase resumes
    where it stopped, since the update counters are saved with it.

    :param save_freq: save a checkpoint every this many offline / warm-up updates (and at the end of each phase);
        <= 0: no phase checkpoints, the phases run in one go
    :param save_path: directory of the checkpoints
    :param name_prefix: checkpoint name prefix (see :func:`phase_checkpoint_name`)
    :param warmup_steps: CFP warm-up updates (default: the model's ``warmup_steps``)
    :param q_loss: actor Q-loss during the warm-up (default: the model's ``warmup_q_loss``)
    :param eval_callback: an ``EvalCallback`` to run once when the phases are over, at online step 0 (the first
        point of the learning curve); None: no extra evaluation
    :param progress_bar: progress bars of the phases (default: when the model's ``verbose >= 1``)
    :param verbose: 1 prints the checkpoint paths
    """

    def __init__(
        self,
        save_freq: int = -1,
        save_path: str | None = None,
        name_prefix: str = "rl_model",
        warmup_steps: int | None = None,
        q_loss: bool | None = None,
        eval_callback: EvalCallback | None = None,
        progress_bar: bool | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(progress_bar=progress_bar, verbose=verbose)
        if save_freq > 0 and save_path is None:
            raise ValueError("ZooPhases needs a save_path when save_freq > 0")
        self.save_freq = int(save_freq)
        self.save_path = save_path
        self.name_prefix = name_prefix
        self.warmup_steps = warmup_steps
        self.q_loss = q_loss
        self.eval_callback = eval_callback
        self.saved: list[str] = []

    def _slice(self, done: int) -> int | None:
        """Updates to run before the next checkpoint (None: all that remain)."""
        if self.save_freq <= 0:
            return None
        return self.save_freq - done % self.save_freq

    def _checkpoint(self, phase: str, updates: int) -> None:
        if self.save_freq <= 0 or self.save_path is None:
            return
        path = os.path.join(self.save_path, phase_checkpoint_name(phase, updates, self.name_prefix))
        self.model.save(path)
        self.saved.append(path)
        if self.verbose >= 1:
            print(f"Saving {phase} checkpoint to {path}")

    def _on_training_start(self) -> None:
        model = self.model
        if not isinstance(model, FlowOffPolicyAlgorithm):
            raise TypeError(f"ZooPhases needs a flow algorithm, got {type(model).__name__}")
        while model.phase == "offline":
            model.pretrain(steps=self._slice(model.offline_updates), progress_bar=self.progress_bar)
            self._checkpoint("offline", model.offline_updates)
        first = True
        while model.paradigm == "cfp" and model.phase == "warmup":
            before = model.warmup_updates
            model.reset_critic_and_warmup(
                self.warmup_steps if first else None,
                self.q_loss if first else None,
                progress_bar=self.progress_bar,
                steps=self._slice(model.warmup_updates),
            )
            first = False
            if model.warmup_updates > before:
                self._checkpoint("warmup", model.warmup_updates)
        if self.eval_callback is not None:
            self._evaluate_now()

    def _evaluate_now(self) -> None:
        """Run the EvalCallback once at the current step (it evaluates when ``n_calls % eval_freq == 0``)."""
        callback = self.eval_callback
        assert callback is not None
        if callback.eval_freq <= 0 or callback.n_calls != 0:
            return
        callback.num_timesteps = self.model.num_timesteps
        callback._on_step()

    def _on_step(self) -> bool:
        return True


class CSVLoggerCallback(BaseCallback):
    """Add a CSV output (``progress.csv``) to the model's logger for the duration of ``learn()``.

    SB3 builds a fresh logger at each ``learn()`` (stdout, plus tensorboard with ``-tb``); this callback appends a
    :class:`~stable_baselines3.common.logger.CSVOutputFormat` to it when the callbacks are initialised, i.e.
    before the offline phase starts, and closes it at the end of training.

    :param path: the CSV file
    :param verbose: callback verbosity
    """

    def __init__(self, path: str, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.path = path
        self._output: CSVOutputFormat | None = None

    def _init_callback(self) -> None:
        logger = self.model.logger
        if self._output is not None and self._output in logger.output_formats:
            return
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        self._output = CSVOutputFormat(self.path)
        logger.output_formats.append(self._output)

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        if self._output is None:
            return
        formats = self.model.logger.output_formats
        if self._output in formats:
            formats.remove(self._output)
        self._output.close()
        self._output = None
