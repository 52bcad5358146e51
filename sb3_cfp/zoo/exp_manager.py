"""RL Zoo's ``ExperimentManager`` with what the flow algorithms need; every Zoo flag keeps its meaning.

:class:`FlowExperimentManager` changes four things, and only for the keys of :data:`sb3_cfp.registry.KEYS`:

1. **Callbacks.** It adds :class:`~sb3_cfp.zoo.callbacks.ZooPhases` (offline / warm-up phases with a checkpoint
   every ``--save-freq`` updates in ``<run dir>/checkpoints/``, then one evaluation at online step 0) and
   :class:`~sb3_cfp.zoo.callbacks.CSVLoggerCallback` (``<run dir>/progress.csv``). With ``--save-replay-buffer``
   the online checkpoints of ``--save-freq`` also save the replay buffer (``rl_model_replay_buffer_<n>_steps.pkl``;
   RL Zoo itself only saves it with the final model).
2. **Continuing (``-i``).** The replay buffer that belongs to the given zip is loaded: ``replay_buffer.pkl`` for a
   final model, ``<prefix>_replay_buffer_<n>_steps.pkl`` for an online checkpoint. With
   ``--truncate-last-trajectory`` (RL Zoo's default) the newest stored transition is marked as a time-limit
   truncation, so that no action chunk runs from the interrupted episode into the next one.
3. **Eval env kwargs.** The eval env gets the YAML's ``env_kwargs`` too (RL Zoo 2.9 passes them to the eval env
   only when ``--env-kwargs`` is also given), unless ``--eval-env-kwargs`` is passed.
4. **Budget (``-n``).** ``-n N`` scales every phase, not only the online one: ``offline_steps``, ``warmup_steps``,
   ``learning_starts`` and ``phase_log_interval`` are multiplied by ``N / n_timesteps`` of the entry (the rule of a
   grid's ``budget.steps``, :func:`sb3_cfp.zoo.budget.scale_phases`), except the keys set with ``-params`` and
   except when continuing with ``-i`` (the loaded model keeps its phases). A run whose online phase would make no
   update (``n_timesteps <= learning_starts``) is refused with a :class:`~sb3_cfp.zoo.budget.BudgetError`.

Phase resumption itself needs nothing here: the phase reached (offline / warm-up / online) and its update counters
are saved in every model zip, so ``learn()`` after loading continues the interrupted phase.
"""

from __future__ import annotations

import os
import re
from typing import Any

from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.utils import ALGOS
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_cfp import registry
from sb3_cfp.common.callbacks import ResetCriticAndWarmup
from sb3_cfp.zoo.budget import check_online_updates, default_learning_starts, scale_phases
from sb3_cfp.zoo.callbacks import CSVLoggerCallback, ZooPhases

_CHECKPOINT_RE = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")


def replay_buffer_path(model_path: str) -> str | None:
    """The replay buffer saved with a model zip, or None if there is none.

    ``<dir>/<prefix>_<n>_steps.zip`` (a ``CheckpointCallback`` checkpoint) goes with
    ``<dir>/<prefix>_replay_buffer_<n>_steps.pkl``; any other zip with ``<dir>/replay_buffer.pkl`` (RL Zoo's final
    save). A phase checkpoint (``checkpoints/<i>-<phase>-<n>/model.zip``, or ``*_updates.zip`` of earlier versions)
    has no buffer: it holds only offline data, which are reloaded.

    :param model_path: path of the model zip
    """
    folder, name = os.path.split(model_path)
    match = _CHECKPOINT_RE.match(name)
    if match is not None:
        candidate = os.path.join(folder, f"{match['prefix']}_replay_buffer_{match['steps']}_steps.pkl")
    elif name.endswith("_updates.zip"):
        return None
    else:
        candidate = os.path.join(folder, "replay_buffer.pkl")
    return candidate if os.path.isfile(candidate) else None


class FlowExperimentManager(ExperimentManager):
    """RL Zoo experiment manager that knows the flow algorithms' phases (see the module docstring).

    Same constructor as :class:`rl_zoo3.exp_manager.ExperimentManager`.
    """

    @property
    def is_flow_algo(self) -> bool:
        """Whether the run uses one of the eight sb3-cfp variants."""
        return self.algo in registry.KEYS

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> tuple[Any, ...]:
        """RL Zoo's preprocessing; the eval env also gets the YAML's ``env_kwargs`` unless ``--eval-env-kwargs``.

        (RL Zoo 2.9 gives the YAML ``env_kwargs`` to the eval env only when ``--env-kwargs`` is also passed, so
        the evaluation would otherwise run on a differently configured env, e.g. another time limit.)

        :raises BudgetError: for a new run whose online phase would make no update
        """
        result = super()._preprocess_hyperparams(hyperparams)
        if self.is_flow_algo:
            if not self.trained_agent:  # a continued run counts its steps from where it stopped
                learning_starts = result[0].get("learning_starts", default_learning_starts(ALGOS[self.algo]))
                check_online_updates(self.n_timesteps, int(learning_starts), f"{self.algo} on {self.env_name.gym_id}")
            self.deterministic_eval = False  # the paper's protocol: stochastic evaluation episodes
            if not self.monitor_kwargs and self._reports_success():
                # the monitor CSVs then carry the success flag: rl_zoo3.plots.plot_train -y success reads it
                self.monitor_kwargs = dict(info_keywords=("is_success",))
            if self._eval_env_kwargs_args is None:
                self.eval_env_kwargs = self.env_kwargs
        return result

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """RL Zoo's entry; with ``-n`` (and no ``-i``) every phase scaled to it, so ``config.yml`` records what ran.

        The keys given with ``-params`` keep their values; the scaled values are printed.
        """
        hyperparams, saved = super().read_hyperparameters()
        if not (self.is_flow_algo and self.n_timesteps > 0 and not self.trained_agent):
            return hyperparams, saved
        scaled = scale_phases(hyperparams, self.n_timesteps, keep=set(self.custom_hyperparams or {}))
        changes = {key: value for key, value in scaled.items() if value != hyperparams.get(key)}
        if changes:
            described = ", ".join(f"{key} {hyperparams[key]} -> {value}" for key, value in changes.items())
            print(f"Scaling every phase to -n {self.n_timesteps}: {described}")
        saved = type(saved)((key, scaled.get(key, value)) for key, value in saved.items())
        return scaled, saved

    def _reports_success(self) -> bool:
        """Whether the env is one of sb3-cfp's (OGBench, Robomimic), whose step info always holds ``is_success``."""
        import gymnasium

        spec = gymnasium.registry.get(self.env_name.gym_id)
        return spec is not None and str(spec.entry_point).startswith("sb3_cfp.")

    def create_callbacks(self) -> None:
        """RL Zoo's callbacks, plus the phase runner and the CSV logger (flow algorithms only)."""
        phase_save_freq = self.save_freq  # in updates; RL Zoo divides its own by n_envs (env steps)
        super().create_callbacks()
        if not self.is_flow_algo:
            return
        for callback in self.callbacks:
            if isinstance(callback, CheckpointCallback):
                callback.save_replay_buffer = self.save_replay_buffer
        eval_callback = next((c for c in self.callbacks if isinstance(c, EvalCallback)), None)
        # A YAML ``callback: sb3_cfp.ResetCriticAndWarmup`` keeps its settings: the phase runner applies them.
        warmup = next((c for c in self.callbacks if isinstance(c, ResetCriticAndWarmup)), None)
        self.callbacks.append(
            ZooPhases(
                save_freq=phase_save_freq,
                save_path=self.save_path,
                warmup_steps=None if warmup is None else warmup.warmup_steps,
                q_loss=None if warmup is None else warmup.q_loss,
                eval_callback=eval_callback,
                progress_bar=True if self.show_progress else None,
                verbose=self.verbose,
            )
        )
        self.callbacks.append(CSVLoggerCallback(os.path.join(self.save_path, "progress.csv")))

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv) -> BaseAlgorithm:
        """Load the ``-i`` model with the YAML keys, and the replay buffer that belongs to it."""
        if not self.is_flow_algo:
            return super()._load_pretrained_agent(hyperparams, env)
        print("Loading pretrained agent")
        kwargs = {k: v for k, v in hyperparams.items() if k not in ("policy", "policy_kwargs")}
        model = ALGOS[self.algo].load(
            self.trained_agent,
            env=env,
            seed=self.seed,
            tensorboard_log=self.tensorboard_log,
            verbose=self.verbose,
            device=self.device,
            **kwargs,
        )
        buffer_path = replay_buffer_path(self.trained_agent)
        if buffer_path is not None:
            print(f"Loading replay buffer {buffer_path}")
            model.load_replay_buffer(buffer_path)
            if self.truncate_last_trajectory:
                model.replay_buffer.close_open_episodes()
        print(
            f"Resuming in phase {str(model.phase)!r}: offline updates {model.offline_updates}/{model.offline_steps}, "
            f"warm-up updates {model.warmup_updates}/{model.warmup_steps}"
        )
        return model
