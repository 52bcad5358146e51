"""Callbacks the RL Zoo CLI adds to runs of the flow algorithms (see :mod:`sb3_cfp.zoo.exp_manager`).

- :class:`ZooPhases` runs the pending offline and CFP warm-up phases, as the default
  :class:`~sb3_cfp.common.callbacks.OfflinePhase` does (through the model's one phase driver), with a
  :class:`~sb3_cfp.common.callbacks.Checkpoint` every ``save_freq`` updates and at the end of each phase, and
  evaluates once when they are over (online step 0). SB3's ``CheckpointCallback`` and ``EvalCallback`` only fire on
  env steps, so without it a run interrupted in the offline or warm-up phase could only resume from its final model.
- :class:`CSVLoggerCallback` adds a ``progress.csv`` output to the model's logger, so the run directory holds the
  logs of every phase (``offline/*``, ``warmup/*``, ``train/*``, ``eval/*``).
"""

from __future__ import annotations

import os

from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.logger import CSVOutputFormat

from sb3_cfp.common.base import FlowOffPolicyAlgorithm
from sb3_cfp.common.callbacks import Checkpoint, OfflinePhase, run_pending_phases

PHASE_CHECKPOINT_DIR = "checkpoints"
"""Folder of the phase checkpoints inside the run directory (``<run>/checkpoints/0-offline-000000200000/model.zip``,
the one checkpoint layout of :mod:`sb3_cfp.common.checkpoint_folder`). RL Zoo's own online checkpoints
(``rl_model_<n>_steps.zip``, ``enjoy --load-last-checkpoint``) stay beside it."""


class ZooPhases(OfflinePhase):
    """Run the pending offline and warm-up phases with periodic checkpoints, then evaluate once.

    It replaces the model's default :class:`~sb3_cfp.common.callbacks.OfflinePhase` (``learn()`` uses an
    ``OfflinePhase`` instance found among its callbacks). Nothing runs twice: a model saved mid-phase resumes
    where it stopped, since the update counters are saved with it.

    :param save_freq: save a checkpoint every this many offline / warm-up updates (and at the end of each phase);
        <= 0: no phase checkpoints
    :param save_path: the run directory; the checkpoints go to its :data:`PHASE_CHECKPOINT_DIR`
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
        warmup_steps: int | None = None,
        q_loss: bool | None = None,
        eval_callback: EvalCallback | None = None,
        progress_bar: bool | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(progress_bar=progress_bar, verbose=verbose)
        if save_freq > 0 and save_path is None:
            raise ValueError("ZooPhases needs a save_path when save_freq > 0")
        self.warmup_steps = warmup_steps
        self.q_loss = q_loss
        self.eval_callback = eval_callback
        self.checkpoint = (
            Checkpoint(os.path.join(save_path, PHASE_CHECKPOINT_DIR), save_freq, online_every=0, keep_last=None,
                       verbose=verbose)
            if save_freq > 0 and save_path is not None
            else None
        )  # fmt: skip

    @property
    def saved(self) -> list[str]:
        """The phase checkpoints written so far (their ``model.zip``), oldest first."""
        return [] if self.checkpoint is None else [str(path / "model.zip") for path in self.checkpoint.saved]

    def _on_training_start(self) -> None:
        model = self.model
        if not isinstance(model, FlowOffPolicyAlgorithm):
            raise TypeError(f"ZooPhases needs a flow algorithm, got {type(model).__name__}")
        run_pending_phases(model, self.warmup_steps, self.q_loss, self.progress_bar, callback=self.checkpoint)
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
