"""SB3 callbacks for the phases: the runners of the pre-online phases, and callbacks that observe them.

- :class:`OfflinePhase` and :class:`ResetCriticAndWarmup` run the offline phase and the CFP warm-up inside
  ``learn()`` (the only call RL Zoo makes), through the model's one phase driver
  (:meth:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm.run_phases`). ``learn()`` inserts them automatically; list
  them yourself (e.g. in an RL Zoo YAML ``callback:`` entry) to change their settings. Both are idempotent: a phase
  that has already run is not run again, and a phase interrupted by a checkpoint resumes where it stopped.
- :class:`PhaseCallback` is an SB3 callback that also sees the updates of the offline and warm-up phases (which take
  no env step) and the end of each phase: :class:`Checkpoint` (atomic, exact-resume checkpoints in every phase, in
  the one checkpoint layout of :mod:`sb3_cfp.common.checkpoint_folder`), :class:`EveryNUpdates` and
  :class:`PhaseEvalCallback` (the paper's evaluation protocol after the offline phase, after the warm-up and during
  online fine-tuning) are built on it.
"""

from __future__ import annotations

import json
import os
import pathlib
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.type_aliases import MaybeCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_cfp.common.atomic import write_atomic
from sb3_cfp.common.checks import check_count
from sb3_cfp.common.evaluation import evaluate_episodes, evaluation_envs


class OfflinePhase(BaseCallback):
    """Run what remains of the offline phase at the start of training (``pretrain()`` / ``pretrain_bc()``).

    :param progress_bar: show a progress bar (default: when the model's ``verbose >= 1``)
    :param verbose: callback verbosity
    """

    def __init__(self, progress_bar: bool | None = None, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.progress_bar = progress_bar

    def _on_training_start(self) -> None:
        self.model.run_phases("warmup", progress_bar=self.progress_bar)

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
        run_pending_phases(self.model, self.warmup_steps, self.q_loss, self.progress_bar)

    def _on_step(self) -> bool:
        return True


def run_pending_phases(
    model: Any,
    warmup_steps: int | None = None,
    q_loss: bool | None = None,
    progress_bar: bool | None = None,
    callback: BaseCallback | None = None,
) -> None:
    """Run every pending pre-online phase of ``model``, with these warm-up settings while a warm-up is to come: what
    :class:`ResetCriticAndWarmup` and RL Zoo's :class:`~sb3_cfp.zoo.callbacks.ZooPhases` do at training start.

    :param model: a flow algorithm
    :param warmup_steps: warm-up updates (default: the model's)
    :param q_loss: keep the actor's Q-loss during warm-up (default: the model's)
    :param progress_bar: show a progress bar per phase
    :param callback: callbacks that observe these phases too (e.g. a :class:`Checkpoint`)
    """
    if model.phase != "online":
        model.set_warmup(warmup_steps, q_loss)
    model.run_phases("online", callback=callback, progress_bar=progress_bar)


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
    """The callbacks of ``learn()``: the phase runners first, the online phase's banner, then the user's callbacks.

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
    return CallbackList([*phases, OnlineBanner(), *(c for c in user if c not in phases)])


class OnlineBanner(BaseCallback):
    """At training start, after the pre-online phases: the online phase's one-line banner (``verbose >= 1``).

    It also makes the logger's tables print above SB3's live progress bar rather than into it
    (:func:`~sb3_cfp.common.progress.print_above_bars`).
    """

    def _on_training_start(self) -> None:
        from sb3_cfp.common.progress import phase_banner, print_above_bars

        print_above_bars(self.model.logger)
        phase_banner(self.model, "online", self.locals["total_timesteps"] - self.model.num_timesteps)

    def _on_step(self) -> bool:
        return True


# ---------------------------------------------------------------------------------------------------------------------
# Callbacks that observe the offline and warm-up phases
# ---------------------------------------------------------------------------------------------------------------------


def _leaves(callback: BaseCallback | None) -> list[BaseCallback]:
    if callback is None:
        return []
    if isinstance(callback, CallbackList):
        return [leaf for child in callback.callbacks for leaf in _leaves(child)]
    return [callback]


class PhaseCallback(BaseCallback):
    """A callback that also sees the updates of the offline and warm-up phases, which take no env step.

    Besides SB3's hooks (``_on_step`` for every online env step, ...), subclasses may implement
    :meth:`_on_update` (after every offline / warm-up update, and after each online ``train()``) and
    :meth:`_on_phase_end` (when the offline or warm-up phase is complete). Returning False stops training.
    Inside ``learn()`` they are notified automatically; ``pretrain(callback=...)`` and
    ``reset_critic_and_warmup(callback=...)`` take them too.
    """

    def on_update(self) -> bool:
        """Called by the model after an update (see the class docstring)."""
        return self._on_update()

    def on_phase_end(self, phase: str) -> bool:
        """Called by the model when ``phase`` ('offline' or 'warmup') is complete.

        :param phase: the phase that just ended
        """
        return self._on_phase_end(phase)

    def _on_update(self) -> bool:
        return True

    def _on_phase_end(self, phase: str) -> bool:
        return True

    def _on_step(self) -> bool:
        return True


def notify_update(callback: BaseCallback | None) -> bool:
    """Tell every :class:`PhaseCallback` in ``callback`` (a callback or a ``CallbackList`` tree) about an update.

    :param callback: the model's callbacks
    :return: False if one of them asks to stop
    """
    return all([leaf.on_update() for leaf in _leaves(callback) if isinstance(leaf, PhaseCallback)])


def notify_phase_end(callback: BaseCallback | None, phase: str) -> bool:
    """Tell every :class:`PhaseCallback` in ``callback`` that ``phase`` is complete.

    :param callback: the model's callbacks
    :param phase: 'offline' or 'warmup'
    :return: False if one of them asks to stop
    """
    return all([leaf.on_phase_end(str(phase)) for leaf in _leaves(callback) if isinstance(leaf, PhaseCallback)])


def phase_update_due(model: Any, every: int) -> bool:
    """Whether the update just made ends a block of ``every`` updates of the offline phase or the warm-up.

    :param model: a flow algorithm (in a pre-online phase: False online)
    :param every: updates per block
    """
    return str(model.phase) != "online" and model.phase_state.updates() % every == 0


class EveryNUpdates(PhaseCallback):
    """Call ``function(model)`` every ``every`` updates of the offline phase or the warm-up, and when either ends
    (the counterpart, in updates, of SB3's ``EveryNTimesteps``).

    :param every: updates between calls
    :param function: what to call, with the model
    :param phases: the phases it applies to ('offline', 'warmup')
    :param verbose: callback verbosity
    """

    def __init__(
        self,
        every: int,
        function: Callable[[Any], None],
        phases: tuple[str, ...] = ("offline", "warmup"),
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.every = check_count("every", every, 1)
        self.function = function
        self.phases = tuple(phases)

    def _on_update(self) -> bool:
        if str(self.model.phase) in self.phases and phase_update_due(self.model, self.every):
            self.function(self.model)
        return True

    def _on_phase_end(self, phase: str) -> bool:
        if phase in self.phases:
            self.function(self.model)
        return True


class Checkpoint(PhaseCallback):
    """Save the model every ``every`` offline / warm-up updates and every ``online_every`` env steps, atomically.

    Each checkpoint is a folder of the one checkpoint layout (:mod:`sb3_cfp.common.checkpoint_folder`, e.g.
    ``0-offline-000000004000``), written under a temporary name and renamed into place, so a process killed in the
    middle leaves the previous checkpoint intact; only the last ``keep_last`` are kept. A checkpoint holds
    everything a resumed run needs to continue exactly (weights, optimisers, phase counters, random state, the action
    queue) and, with ``save_replay_buffer``, the online rows of the replay buffer (the offline data are reloaded).
    The ends of the offline phase and of the warm-up are saved too. Online checkpoints are taken right after the
    update of their env step, so a resumed run repeats no update and skips none.

    Resume with ``sb3_cfp.load_checkpoint(save_dir, env=...)``, then ``learn(remaining, reset_num_timesteps=False)``.

    :param save_dir: directory of the checkpoints
    :param every: offline / warm-up updates between checkpoints
    :param online_every: env steps between online checkpoints (default: ``every``); <= 0: none online
    :param keep_last: how many checkpoints to keep (>= 1; None: all)
    :param save_replay_buffer: also save the online replay rows (online checkpoints)
    :param extra: returns the JSON records stored with each checkpoint (``meta.json``'s ``extra``), called as it is
        saved
    :param verbose: 1 prints each path
    """

    def __init__(
        self,
        save_dir: str | os.PathLike[str],
        every: int,
        online_every: int | None = None,
        keep_last: int | None = 2,
        save_replay_buffer: bool = False,
        extra: Callable[[], dict[str, Any]] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.save_dir = pathlib.Path(save_dir)
        self.every = check_count("every", every, 1)
        self.online_every = self.every if online_every is None else int(online_every)
        self.keep_last = None if keep_last is None else check_count("keep_last", keep_last, 1)
        self.save_replay_buffer = bool(save_replay_buffer)
        self.extra = extra
        self.saved: list[pathlib.Path] = []
        self.wall_s = 0.0
        self._last_online_save = -1

    def _init_callback(self) -> None:
        self.save_dir.mkdir(parents=True, exist_ok=True)

    def _on_update(self) -> bool:
        model = self.model
        if str(model.phase) != "online":
            if phase_update_due(model, self.every):
                self.save()
        elif self.online_every > 0 and model.num_timesteps % self.online_every == 0:
            self.save()
        return True

    def _on_step(self) -> bool:
        model = self.model
        # Before learning starts there is no update to hang the online checkpoints on.
        if self.online_every > 0 and model.num_timesteps <= model.learning_starts:
            if model.num_timesteps % self.online_every == 0:
                self.save()
        return True

    def _on_phase_end(self, phase: str) -> bool:
        self.save()
        return True

    def save(self) -> pathlib.Path:
        """Write one checkpoint now (online: once per env step), then drop the oldest beyond ``keep_last``.

        :return: the checkpoint folder
        """
        from sb3_cfp.common.checkpoint_folder import save_checkpoint

        online = str(self.model.phase) == "online"
        if online and self.model.num_timesteps == self._last_online_save:
            return self.saved[-1]
        start = time.perf_counter()
        extra = None if self.extra is None else self.extra()
        path = save_checkpoint(self.model, self.save_dir, self.keep_last, extra, online_buffer=self.save_replay_buffer)
        self.wall_s += time.perf_counter() - start
        self.model.last_checkpoint = str(path)
        self.saved.append(path)
        if online:
            self._last_online_save = self.model.num_timesteps
        if self.verbose >= 1:
            print(f"Saved checkpoint {path}")
        return path


class PhaseEvalCallback(PhaseCallback):
    """Evaluate the policy with the paper's protocol at the end of the offline phase, after the warm-up, every
    ``eval_freq`` online env steps (and optionally every ``eval_every_updates`` offline / warm-up updates).

    Each evaluation is :func:`~sb3_cfp.common.evaluation.evaluate_episodes`, the protocol every evaluator of the
    package runs: ``n_eval_episodes`` episodes of the evaluation env with the stochastic policy, chunks executed open
    loop, success read from the final step's ``info`` (``success``, else ``is_success``); episode ``i`` starts from
    the env reset with seed ``eval_seed + i`` and draws its noise from a generator seeded the same way, at every
    evaluation point (paired comparisons), and an evaluation leaves the random streams of training as they were. A
    ``DummyVecEnv`` of several copies of the env runs that many episodes side by side with one policy call per step.

    Each evaluation is logged (``eval/success_rate``, ``eval/mean_reward`` and ``eval/mean_ep_length``, SB3's
    ``EvalCallback`` keys, with ``eval/phase``) and appended to :attr:`records`: where it ran (``label``, ``phase``,
    ``offline_updates``, ``warmup_updates``, ``num_timesteps``, ``n_updates``) followed by its
    :class:`~sb3_cfp.common.evaluation.EvaluationRecord`. With ``log_path`` the records are also written
    (atomically) to that JSON file.

    :param eval_env: the evaluation env: a gymnasium env or a ``DummyVecEnv`` of copies of one env
    :param n_eval_episodes: episodes per evaluation (the paper: 50)
    :param eval_freq: online env steps between evaluations (<= 0: none online); online step 0 is the evaluation
        after the warm-up (CFP) or after the offline phase (O2O)
    :param eval_every_updates: also evaluate every this many offline / warm-up updates (None: only at phase ends)
    :param deterministic: use the deterministic policy (the paper's protocol is stochastic)
    :param log_path: a JSON file for the records (None: keep them in memory only)
    :param eval_seed: seed of evaluation episode 0 (episode ``i``: ``eval_seed + i``), the same at every point
    :param verbose: 1 prints each evaluation
    """

    def __init__(
        self,
        eval_env: gym.Env | VecEnv,
        n_eval_episodes: int = 50,
        eval_freq: int = 100_000,
        eval_every_updates: int | None = None,
        deterministic: bool = False,
        log_path: str | os.PathLike[str] | None = None,
        eval_seed: int = 0,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.eval_env = eval_env
        self.eval_envs = evaluation_envs(eval_env)
        self.eval_seed = check_count("eval_seed", eval_seed, 0)
        self.n_eval_episodes = check_count("n_eval_episodes", n_eval_episodes, 1)
        self.eval_freq = int(eval_freq)
        self.eval_every_updates = (
            None if eval_every_updates is None else check_count("eval_every_updates", eval_every_updates, 1)
        )
        self.deterministic = bool(deterministic)
        self.log_path = None if log_path is None else pathlib.Path(log_path)
        self.records: list[dict[str, Any]] = []

    def _on_update(self) -> bool:
        model = self.model
        if self.eval_every_updates is None or str(model.phase) == "online":
            return True
        if model.phase_state.updates() % self.eval_every_updates == 0:
            self.evaluate(f"during_{model.phase}")
        return True

    def _on_phase_end(self, phase: str) -> bool:
        self.evaluate(f"after_{phase}")
        return True

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.model.num_timesteps % self.eval_freq == 0:
            self.evaluate("online")
        return True

    def evaluate(self, label: str) -> dict[str, Any]:
        """Run one evaluation now and record it.

        :param label: where in the run it happens (``after_offline``, ``after_warmup``, ``online``, ...)
        :return: the record
        """
        model = self.model
        result = evaluate_episodes(
            model.policy, self.eval_envs, self.n_eval_episodes, self.eval_seed, deterministic=self.deterministic
        )
        record = {
            "label": label,
            "phase": str(model.phase),
            "offline_updates": model.offline_updates,
            "warmup_updates": model.warmup_updates,
            "num_timesteps": model.num_timesteps,
            "n_updates": model._n_updates,
            **result,
        }
        self.records.append(record)
        self.logger.record("eval/success_rate", result["success_rate"])
        self.logger.record("eval/mean_reward", result["return_mean"])
        self.logger.record("eval/mean_ep_length", float(np.mean(result["lengths"])))
        self.logger.record("eval/phase", label)
        if self.log_path is not None:
            payload = json.dumps(self.records, indent=1).encode()
            write_atomic(self.log_path, lambda handle: handle.write(payload))
        if self.verbose >= 1:
            print(f"[eval {label}] success {result['success_rate']:.2f} over {result['episodes']} episodes")
        return record
