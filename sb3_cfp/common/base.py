"""The off-policy algorithm shared by every flow method: phase bookkeeping, updates, chunked acting, save lists.

Phases (paper Alg. ``alg:trad_o2o`` and ``alg:our_cfp``):

==========  ==========================================  ==============================================
phase       conventional O2O (``paradigm = "o2o"``)       Critic-Free Pretraining (``paradigm = "cfp"``)
==========  ==========================================  ==============================================
offline     actor + critic on D (``pretrain()``)          actor offline loss only, no critic
                                                         (``pretrain_bc()``)
warm-up     --                                          fresh critic, actor + critic on D only
                                                         (``reset_critic_and_warmup()``)
online      actor + critic on B = D + online data        same
==========  ==========================================  ==============================================

The paradigm is a class attribute: a ``*_CFP`` class differs from its O2O sibling only by which phases run and
which losses are on in each. ``learn()`` -- the only call RL Zoo makes -- first runs whatever phase has not run
yet (through the callbacks of :mod:`sb3_cfp.common.callbacks`), then does online fine-tuning. Warm-up updates
involve no env steps and do not count toward ``total_timesteps``.

An algorithm subclass provides only :meth:`FlowOffPolicyAlgorithm._actor_loss` (its actor objective); the TD
loss, whose target action is ``policy.sample_chunks(s_{t+h})``, is shared.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import configure_logger

from sb3_cfp.common.buffers import ChunkReplayBuffer, ChunkSamples
from sb3_cfp.common.chunking import ActionQueue
from sb3_cfp.common.networks import aggregate_q, polyak_update_
from sb3_cfp.common.policies import FlowPolicy

SelfFlowAlgorithm = TypeVar("SelfFlowAlgorithm", bound="FlowOffPolicyAlgorithm")

PHASES = ("offline", "warmup", "online")


def check_count(name: str, value: Any, minimum: int) -> int:
    """Validate an integer hyperparameter (integral floats such as YAML's ``1e6`` are accepted).

    :param name: parameter name for the error message
    :param value: the value
    :param minimum: smallest allowed value
    :raises ValueError: naming the parameter
    """
    integral = isinstance(value, (int, np.integer)) or (isinstance(value, float) and value.is_integer())
    if isinstance(value, bool) or not integral:
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if int(value) < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def check_real(name: str, value: Any, low: float, high: float, low_open: bool = False) -> float:
    """Validate a real hyperparameter in ``[low, high]`` (``(low, high]`` with ``low_open``); NaN/inf are rejected.

    :param name: parameter name for the error message
    :param value: the value
    :param low: lower bound
    :param high: upper bound
    :param low_open: exclude ``low`` itself
    :raises ValueError: naming the parameter
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value < low or value > high or (low_open and value == low):
        bracket = "(" if low_open else "["
        raise ValueError(f"{name} must lie in {bracket}{low}, {high}], got {value}")
    return value


class FlowOffPolicyAlgorithm(OffPolicyAlgorithm):
    """Base class of FQL, QC, QCFQL and QCFQL-nstep in both paradigms.

    :param policy: policy class or alias ('MlpPolicy')
    :param env: environment or registered env id (e.g. ``cube-double-play-singletask-task2-v0``)
    :param dataset: the offline data: an ``OfflineDataset``, a dataset/env id or file path understood by
        :func:`sb3_cfp.datasets.load_dataset`, or None to use the env id. Loaded lazily (first phase that needs
        it), never at construction.
    :param dataset_kwargs: keyword arguments of the loader (e.g. ``{"dataset_dir": "~/.ogbench/data"}``)
    :param offline_steps: offline gradient steps (paper: 1M)
    :param warmup_steps: CFP warm-up gradient steps on D with a fresh critic (paper: ``tab:cfp_warmup_steps``,
        default 10k); must be 0/None for O2O
    :param warmup_q_loss: CFP only; False reproduces the paper's ablation where the actor keeps its offline
        objective (no Q-loss) during warm-up (``fig:ablation_qloss``)
    :param learning_rate: Adam learning rate of every network (paper: 3e-4)
    :param buffer_size: capacity of the online part of the replay buffer (offline data are kept beside it)
    :param learning_starts: online env steps before the first online update. Unlike SB3, actions always come
        from the (pretrained) policy, never from uniform random sampling
    :param batch_size: minibatch size (paper: 256)
    :param tau: target critic Polyak rate (paper: 0.005)
    :param gamma: discount (paper: 0.99); chunks use sum_i gamma^i r_{t+i} and gamma^h for the bootstrap
    :param train_freq: update the model every ``train_freq`` env steps
    :param gradient_steps: gradient steps per rollout (UTD ratio with ``train_freq=1``)
    :param horizon: action chunk length h (None: the algorithm's default)
    :param flow_steps: Euler steps K of the BC flow (None: the algorithm's default)
    :param q_agg: aggregation of the ensemble in TD targets: 'mean' (reference default) or 'min'
    :param offline_ratio: None (uniform over offline + online data, as the references) or a fixed fraction of
        offline samples per online batch
    :param phase_log_interval: log (dump) every this many offline / warm-up updates
    :param action_noise: optional extra exploration noise (the references use none)
    :param policy_kwargs: extra policy arguments (``net_arch``, ``n_critics``, ...)
    :param stats_window_size: SB3 episode statistics window
    :param tensorboard_log: tensorboard log directory
    :param verbose: 0, 1 (info) or 2 (debug)
    :param seed: random seed
    :param device: torch device
    :param _init_setup_model: build the networks at construction (SB3 ``load`` passes False)
    """

    policy: FlowPolicy
    replay_buffer: ChunkReplayBuffer
    paradigm: ClassVar[str] = "o2o"
    default_horizon: ClassVar[int] = 1
    default_flow_steps: ClassVar[int] = 10
    uses_one_step: ClassVar[bool] = True
    backpropagates_q: ClassVar[bool] = True

    def __init__(
        self,
        policy: str | type[FlowPolicy],
        env: GymEnv | str,
        dataset: Any = None,
        dataset_kwargs: dict[str, Any] | None = None,
        offline_steps: int = 1_000_000,
        warmup_steps: int | None = None,
        warmup_q_loss: bool = True,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 0,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        horizon: int | None = None,
        flow_steps: int | None = None,
        q_agg: str = "mean",
        offline_ratio: float | None = None,
        phase_log_interval: int = 1000,
        action_noise: ActionNoise | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        self.env_id = env if isinstance(env, str) else None
        if isinstance(env, str):
            self._check_env_id(env)
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size=check_count("buffer_size", buffer_size, 1),
            learning_starts=check_count("learning_starts", learning_starts, 0),
            batch_size=check_count("batch_size", batch_size, 1),
            tau=check_real("tau", tau, 0.0, 1.0, low_open=True),
            gamma=check_real("gamma", gamma, 0.0, 1.0),
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=ChunkReplayBuffer,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            support_multi_env=True,
            supported_action_spaces=(spaces.Box,),
        )
        if not callable(learning_rate):
            check_real("learning_rate", learning_rate, 0.0, math.inf, low_open=True)
        self.dataset_kwargs = dict(dataset_kwargs or {})
        self.dataset: str | None = None
        self.in_memory_dataset: str | None = None  # name of an in-memory dataset (not saved with the model)
        self._dataset_obj: Any = None
        self.set_dataset(dataset)
        self.offline_steps = check_count("offline_steps", offline_steps, 0)
        if self.paradigm == "cfp":
            self.warmup_steps = check_count("warmup_steps", 10_000 if warmup_steps is None else warmup_steps, 0)
        else:
            if warmup_steps not in (None, 0):
                raise ValueError(
                    f"{type(self).__name__} is conventional O2O and has no warm-up phase; "
                    f"got warmup_steps={warmup_steps} (use the *_CFP variant)"
                )
            self.warmup_steps = 0
        self.warmup_q_loss = bool(warmup_q_loss)
        self.horizon = check_count("horizon", self.default_horizon if horizon is None else horizon, 1)
        self.flow_steps = check_count("flow_steps", self.default_flow_steps if flow_steps is None else flow_steps, 1)
        if q_agg not in ("mean", "min"):
            raise ValueError(f"q_agg must be 'mean' or 'min', got {q_agg!r}")
        self.q_agg = q_agg
        if offline_ratio is not None:
            check_real("offline_ratio", offline_ratio, 0.0, 1.0)
        self.offline_ratio = offline_ratio
        self.phase_log_interval = check_count("phase_log_interval", phase_log_interval, 1)
        self.policy_kwargs.update(
            horizon=self.horizon, flow_steps=self.flow_steps, q_agg=q_agg, use_one_step=self.uses_one_step
        )
        self.replay_buffer_kwargs.update(horizon=self.horizon, gamma=self.gamma, offline_ratio=offline_ratio)
        # Phase bookkeeping (saved with the model).
        self.offline_updates = 0
        self.warmup_updates = 0
        self.offline_done = self.offline_steps == 0
        self.critic_reset_done = False
        self.warmup_done = self.paradigm != "cfp"
        self._rollout_queue: ActionQueue | None = None
        self._rollout_episode_start: np.ndarray | None = None
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup
    @staticmethod
    def _check_env_id(env_id: str) -> None:
        import gymnasium as gym

        import sb3_cfp.envs  # noqa: F401  (registers the project's ids)

        if env_id not in gym.registry:
            close = [k for k in gym.registry if env_id.split("-")[0] in k][:8]
            raise ValueError(f"unknown env id {env_id!r}" + (f"; similar registered ids: {close}" if close else ""))

    def _setup_model(self) -> None:
        if self.replay_buffer_class is None or not issubclass(self.replay_buffer_class, ChunkReplayBuffer):
            raise TypeError("flow algorithms need a ChunkReplayBuffer (replay_buffer_class)")
        super()._setup_model()
        self._create_aliases()

    def _create_aliases(self) -> None:
        self.actor_bc_flow = self.policy.actor_bc_flow
        self.actor_onestep = self.policy.actor_onestep
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "actor_bc_flow",
            "actor_onestep",
            "critic",
            "critic_target",
            "_dataset_obj",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.actor_optimizer", "policy.critic_optimizer"], []

    # ------------------------------------------------------------------ phases
    @property
    def phase(self) -> str:
        """The phase the next training call runs: 'offline', 'warmup' (CFP only) or 'online'."""
        if not self.offline_done:
            return "offline"
        if not self.warmup_done:
            return "warmup"
        return "online"

    def set_dataset(self, dataset: Any, **dataset_kwargs: Any) -> None:
        """Set the offline data source (e.g. after ``load()`` of a model built from an in-memory dataset).

        :param dataset: an ``OfflineDataset`` or a name understood by :func:`sb3_cfp.datasets.load_dataset`
        :param dataset_kwargs: loader arguments
        """
        if dataset is None or isinstance(dataset, str):
            self.dataset, self._dataset_obj, self.in_memory_dataset = dataset, None, None
        else:
            self.dataset, self._dataset_obj = None, dataset
            self.in_memory_dataset = str(getattr(dataset, "name", type(dataset).__name__))
        self.dataset_kwargs.update(dataset_kwargs)

    def _resolve_dataset(self) -> Any:
        if self.dataset is not None and not isinstance(self.dataset, str):  # e.g. ``load(path, dataset=obj)``
            self.set_dataset(self.dataset)
        if self._dataset_obj is not None:
            return self._dataset_obj
        if self.dataset is None and self.in_memory_dataset is not None:
            raise ValueError(
                f"{type(self).__name__} needs offline data: it was built from the in-memory dataset "
                f"{self.in_memory_dataset!r}, which is not saved with the model; pass dataset=... to load() "
                "or call model.set_dataset(...)"
            )
        name = self.dataset or self.env_id
        if name is None:
            spec = self.env.get_attr("spec")[0] if self.env is not None else None
            name = getattr(spec, "id", None)
        if name is None:
            raise ValueError(
                f"{type(self).__name__} needs offline data: pass dataset=<OfflineDataset or dataset id> "
                "(or build the model from a registered env id that has a dataset)"
            )
        from sb3_cfp.datasets import load_dataset  # the one edge from common/ to the data layer

        return load_dataset(name, **self.dataset_kwargs)

    def ensure_offline_data(self) -> None:
        """Load the offline dataset into the replay buffer if it is not there yet (validated against the env)."""
        if self.replay_buffer.offline_size > 0:
            return
        from sb3_cfp.datasets.core import check_spaces

        dataset = self._resolve_dataset()
        check_spaces(dataset, self.observation_space, self.action_space)
        self.replay_buffer.prefill(dataset)
        if self.verbose >= 1:
            print(f"Loaded {len(dataset)} offline transitions from {getattr(dataset, 'name', 'dataset')}")

    def _ensure_logger(self, tb_log_name: str | None = None) -> None:
        if getattr(self, "_logger", None) is None:
            name = tb_log_name or type(self).__name__
            self.set_logger(configure_logger(self.verbose, self.tensorboard_log, name, reset_num_timesteps=True))

    def pretrain(
        self: SelfFlowAlgorithm, steps: int | None = None, progress_bar: bool | None = None
    ) -> SelfFlowAlgorithm:
        """Run (more of) the offline phase: O2O trains actor and critic; CFP only the actor (no critic).

        :param steps: number of updates to run now (default: what remains of ``offline_steps``)
        :param progress_bar: show a progress bar (default: when ``verbose >= 1``)
        """
        if self.phase != "offline":
            raise RuntimeError(f"the offline phase is over (current phase: {self.phase})")
        remaining = self.offline_steps - self.offline_updates
        steps = remaining if steps is None else min(check_count("steps", steps, 1), remaining)
        self.ensure_offline_data()
        self._ensure_logger()
        critic = self.paradigm == "o2o"
        self._run_updates("offline", steps, critic=critic, q_loss=critic, source="offline", progress_bar=progress_bar)
        if self.offline_updates >= self.offline_steps:
            self.offline_done = True
        return self

    def pretrain_bc(
        self: SelfFlowAlgorithm, steps: int | None = None, progress_bar: bool | None = None
    ) -> SelfFlowAlgorithm:
        """Critic-free pretraining (CFP offline phase): the actor's offline loss only, the critic untouched.

        :param steps: number of updates to run now (default: what remains of ``offline_steps``)
        :param progress_bar: show a progress bar (default: when ``verbose >= 1``)
        """
        if self.paradigm != "cfp":
            raise RuntimeError(
                f"{type(self).__name__} is conventional O2O: its offline phase trains the critic too; use pretrain() "
                "or the *_CFP variant"
            )
        return self.pretrain(steps, progress_bar)

    def reset_critic_and_warmup(
        self: SelfFlowAlgorithm,
        warmup_steps: int | None = None,
        q_loss: bool | None = None,
        progress_bar: bool | None = None,
        steps: int | None = None,
    ) -> SelfFlowAlgorithm:
        """CFP warm-up: a fresh critic (and target, and critic optimiser), then actor + critic updates on D only.

        The actor's weights and optimiser state carry over from the offline phase. Resuming a saved model in the
        middle of the warm-up continues it without a second reset.

        :param warmup_steps: total warm-up updates (default: ``self.warmup_steps``); 0 is allowed
        :param q_loss: include the actor's Q-loss during warm-up (default: ``self.warmup_q_loss``)
        :param progress_bar: show a progress bar (default: when ``verbose >= 1``)
        :param steps: run at most this many warm-up updates now (default: all that remain)
        """
        if self.paradigm != "cfp":
            raise RuntimeError(f"{type(self).__name__} is conventional O2O: it keeps its offline critic")
        if self.phase == "online":
            raise RuntimeError("the warm-up is over; the model is in the online phase")
        if warmup_steps is not None:
            self.warmup_steps = check_count("warmup_steps", warmup_steps, 0)
        if q_loss is not None:
            self.warmup_q_loss = bool(q_loss)
        self.offline_done = True
        self.ensure_offline_data()
        self._ensure_logger()
        if not self.critic_reset_done:
            self.policy.reset_critic()
            self._create_aliases()
            self.critic_reset_done = True
        remaining = max(self.warmup_steps - self.warmup_updates, 0)
        steps = remaining if steps is None else min(check_count("steps", steps, 1), remaining)
        self._run_updates(
            "warmup", steps, critic=True, q_loss=self.warmup_q_loss, source="offline", progress_bar=progress_bar
        )
        if self.warmup_updates >= self.warmup_steps:
            self.warmup_done = True
        return self

    def _phase_callbacks(self, callback: MaybeCallback, progress_bar: bool) -> CallbackList:
        from sb3_cfp.common.callbacks import OfflinePhase, ResetCriticAndWarmup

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
        if self.paradigm == "cfp":
            warmup = next((c for c in user if isinstance(c, ResetCriticAndWarmup)), None)
            phases.append(warmup or ResetCriticAndWarmup(progress_bar=progress_bar))
        return CallbackList(phases + [c for c in user if c not in phases])

    def learn(
        self: SelfFlowAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfFlowAlgorithm:
        """Run the pending offline / warm-up phases, then ``total_timesteps`` online env steps.

        :param total_timesteps: online environment steps (primitive steps, also with action chunks)
        :param callback: SB3 callback(s); :class:`~sb3_cfp.common.callbacks.ResetCriticAndWarmup` or
            :class:`~sb3_cfp.common.callbacks.OfflinePhase` instances given here replace the default ones
        :param log_interval: dump logs every this many episodes (SB3 semantics)
        :param tb_log_name: tensorboard run name (default: the class name)
        :param reset_num_timesteps: SB3 semantics
        :param progress_bar: progress bars for every phase
        """
        check_count("total_timesteps", total_timesteps, 1)
        callbacks = self._phase_callbacks(callback, progress_bar)
        self.ensure_offline_data()
        return super().learn(
            total_timesteps,
            callback=callbacks,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        env_reset = reset_num_timesteps or self._last_obs is None
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        if env_reset or self._rollout_episode_start is None:
            self._rollout_episode_start = np.ones(self.n_envs, dtype=bool)
        return result

    # ------------------------------------------------------------------ acting
    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Always act with the policy (a pretrained actor acts from the first online step); chunks run open loop."""
        assert self._last_obs is not None
        actions, self._rollout_queue = self.policy.predict(
            self._last_obs, state=self._rollout_queue, episode_start=self._rollout_episode_start
        )
        self._rollout_episode_start = np.zeros(n_envs, dtype=bool)
        scaled = self.policy.scale_action(actions)
        if action_noise is not None:
            scaled = np.clip(scaled + action_noise(), -1.0, 1.0)
        return self.policy.unscale_action(scaled), scaled

    def _store_transition(
        self,
        replay_buffer: Any,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)
        self._rollout_episode_start = np.asarray(dones, dtype=bool).copy()

    # ------------------------------------------------------------------ updates
    def _actor_loss(self, batch: ChunkSamples, q_loss: bool) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """The algorithm's actor objective on a batch. :param q_loss: include the Q-loss term."""
        raise NotImplementedError

    def _critic_loss(self, batch: ChunkSamples) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """h-step TD loss (``eq:fql_critic_loss``, ``eq:qcfql_critic_loss``, ``eq:qc_critic_loss``).

        ``y = sum_{i<h} gamma^i r_{t+i} + gamma^h * mask * agg_E Q_target(s_{t+h}, a')`` with
        ``a' = policy.sample_chunks(s_{t+h})`` (no gradient); samples whose chunk crosses an episode end before
        its last step get weight 0 (the mean still divides by E * B, as the references).
        """
        with th.no_grad():
            next_actions = self.policy.sample_chunks(batch.next_observations)
            target_q = aggregate_q(self.policy.critic_target(batch.next_observations, next_actions), self.q_agg)
            target = batch.rewards + (self.gamma**self.horizon) * batch.masks * target_q
        q = self.policy.critic(batch.observations, batch.actions.flatten(1))
        loss = ((q - target.unsqueeze(0)).pow(2) * batch.valid[:, -1]).mean()
        return loss, {"critic_loss": loss.detach(), "q_mean": q.detach().mean(), "target_mean": target.mean()}

    def _gradient_step(self, batch: ChunkSamples, critic: bool, q_loss: bool) -> dict[str, th.Tensor]:
        """One update from the same pre-update parameters: both losses first, then both optimiser steps.

        The target critic is moved toward the *pre-update* critic (the references' order,
        ``seohongpark/fql@agents/fql.py``).
        """
        info: dict[str, th.Tensor] = {}
        total = th.zeros((), device=self.device)
        if critic:
            critic_loss, critic_info = self._critic_loss(batch)
            total = total + critic_loss
            info.update(critic_info)
        actor_loss, actor_info = self._actor_loss(batch, q_loss=critic and q_loss)
        info.update(actor_info)
        info["actor_loss"] = actor_loss.detach()
        total = total + actor_loss
        policy = self.policy
        policy.actor_optimizer.zero_grad(set_to_none=True)
        if critic:
            policy.critic_optimizer.zero_grad(set_to_none=True)
        total.backward()
        if critic:
            polyak_update_(list(policy.critic.parameters()), list(policy.critic_target.parameters()), self.tau)
            policy.critic_optimizer.step()
        policy.actor_optimizer.step()
        return info

    def _record(self, prefix: str, infos: dict[str, list[th.Tensor]]) -> None:
        for key, values in infos.items():
            self.logger.record(f"{prefix}/{key}", th.stack(values).mean().item())

    def _run_updates(
        self, phase: str, steps: int, critic: bool, q_loss: bool, source: str, progress_bar: bool | None
    ) -> None:
        """Run ``steps`` offline or warm-up updates with periodic logging and an optional progress bar."""
        if steps <= 0:
            return
        show = self.verbose >= 1 if progress_bar is None else progress_bar
        bar = None
        if show:
            from tqdm.auto import tqdm

            bar = tqdm(total=steps, desc=f"{type(self).__name__} {phase}", unit="upd", dynamic_ncols=True)
        self.policy.set_training_mode(True)
        infos: dict[str, list[th.Tensor]] = defaultdict(list)
        start = time.time()
        for i in range(steps):
            batch = self.replay_buffer.sample(self.batch_size, source=source)
            for key, value in self._gradient_step(batch, critic=critic, q_loss=q_loss).items():
                infos[key].append(value)
            self._n_updates += 1
            if phase == "offline":
                self.offline_updates += 1
            else:
                self.warmup_updates += 1
            if bar is not None:
                bar.update(1)
            if (i + 1) % self.phase_log_interval == 0 or i + 1 == steps:
                self._record(phase, infos)
                infos.clear()
                done = self.offline_updates if phase == "offline" else self.warmup_updates
                self.logger.record(f"{phase}/updates", done)
                self.logger.record(f"{phase}/updates_per_second", (i + 1) / max(time.time() - start, 1e-9))
                self.logger.record("time/phase", phase)
                self.logger.dump(step=self._n_updates)
        if bar is not None:
            bar.close()

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        """Online updates (called by SB3's ``learn`` loop): actor + critic on the full replay buffer."""
        if self.phase != "online":
            raise RuntimeError(f"online training called during the {self.phase} phase")
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.policy.actor_optimizer, self.policy.critic_optimizer])
        infos: dict[str, list[th.Tensor]] = defaultdict(list)
        for _ in range(gradient_steps):
            batch = self.replay_buffer.sample(batch_size, source="all")
            for key, value in self._gradient_step(batch, critic=True, q_loss=True).items():
                infos[key].append(value)
        self._n_updates += gradient_steps
        self._record("train", infos)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("time/phase", "online")
