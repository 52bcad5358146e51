"""The off-policy algorithm shared by every flow method: the phase schedule, one update loop, chunked acting.

A ``*_CFP`` class differs from its O2O sibling only by its ``paradigm``, i.e. by which phases run and which losses
are on in each (:func:`~sb3_cfp.common.phases.phase_losses`). ``learn()`` -- the only call RL Zoo makes -- first
runs whatever phase has not run yet (through the callbacks of :mod:`sb3_cfp.common.callbacks`), then does online
fine-tuning. Every way of running the offline phase or the warm-up ends in :meth:`FlowOffPolicyAlgorithm.run_phases`
(:class:`~sb3_cfp.common.phases.PhaseDriver`). Warm-up updates involve no env steps and do not count toward
``total_timesteps``.

One update, from the buffer to the optimiser step (:meth:`FlowOffPolicyAlgorithm._update`):
``replay_buffer.sample`` -> the algorithm's ``_actor_loss`` and the shared TD loss
:func:`~sb3_cfp.common.objective.td_loss` (both from the same pre-update parameters) -> one backward pass ->
Polyak update of the target toward the pre-update critic -> the optimiser steps. An algorithm subclass provides
only its actor objective; the loss pieces it shares with the others are in :mod:`sb3_cfp.common.objective`.
"""

from __future__ import annotations

import inspect
from collections import defaultdict
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, RolloutReturn, Schedule, TrainFreq
from stable_baselines3.common.utils import configure_logger, update_learning_rate
from stable_baselines3.common.vec_env import VecEnv

from sb3_cfp.common.buffers import ChunkReplayBuffer, ChunkSamples
from sb3_cfp.common.checks import check_count, check_offline_ratio, check_positive_real, check_q_agg, check_real
from sb3_cfp.common.chunking import ActionQueue
from sb3_cfp.common.compiled_update import CompiledUpdate
from sb3_cfp.common.networks import polyak_update_
from sb3_cfp.common.objective import (
    DivergenceError,  # noqa: F401  (importable from here, where it was defined before)
    StepNoise,
    compiled_or_none,
    divergence_error,
    draw_noise,
    gradient_norm,
    td_loss,
    total_loss,
)
from sb3_cfp.common.persistence import FlowPersistence
from sb3_cfp.common.phases import Phase, PhaseDriver, PhaseState, first_phase, phase_losses
from sb3_cfp.common.policies import FlowPolicy
from sb3_cfp.common.precision import check_precision, warn_if_bf16_emulated
from sb3_cfp.common.validation import check_env_id, check_no_memory_optimisation, check_replay_buffer_class
from sb3_cfp.datasets import DatasetRef, check_spaces

SelfFlowAlgorithm = TypeVar("SelfFlowAlgorithm", bound="FlowOffPolicyAlgorithm")


def base_arguments(arguments: dict[str, Any]) -> dict[str, Any]:
    """The arguments of :meth:`FlowOffPolicyAlgorithm.__init__` among a subclass constructor's ``locals()``.

    Algorithm constructors list every argument explicitly (as SB3's do, for IDEs and autodoc) and pass the shared
    ones on with ``super().__init__(**base_arguments(locals()))``.

    :param arguments: ``locals()`` of the subclass's ``__init__``
    """
    names = inspect.signature(FlowOffPolicyAlgorithm.__init__).parameters
    return {name: value for name, value in arguments.items() if name in names and name != "self"}


class FlowOffPolicyAlgorithm(FlowPersistence, OffPolicyAlgorithm):
    """Base class of FQL, QC, QCFQL and QCFQL-nstep in both paradigms.

    :param policy: policy class or alias ('MlpPolicy')
    :param env: environment or registered env id (e.g. ``cube-double-play-singletask-task2-v0``)
    :param dataset: the offline data: an ``OfflineDataset``, a dataset/env id or file path understood by
        :func:`sb3_cfp.datasets.load_dataset`, or None to use the env id. Loaded lazily (first phase that needs
        it), never at construction
    :param dataset_kwargs: keyword arguments of the loader (e.g. ``{"dataset_dir": "~/.ogbench/data"}``)
    :param offline_steps: offline gradient steps (paper: 1M)
    :param warmup_steps: CFP warm-up gradient steps on D with a fresh critic (the paper's warm-up steps table;
        default 10k); must be 0/None for O2O
    :param warmup_q_loss: CFP only; False reproduces the paper's ablation where the actor keeps its offline
        objective (no Q-loss) during the warm-up (section "Should we allow the fresh critic to guide actor?")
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
    :param offline_shard_interval: for a dataset stored as shards (OGBench's 100M sets), hold one shard at a time
        and move to the next every this many offline updates; online fine-tuning then keeps the shard in use (the
        QC reference's ``--dataset_replace_interval``). None loads every shard at once
    :param divergence_guard: stop with a :class:`~sb3_cfp.common.objective.DivergenceError` (naming the phase, the
        update and the loss term) as soon as a loss or the gradient norm is not finite, before the update is applied
    :param precision: 'fp32', or 'bf16' matmuls with fp32 master weights, fp32 optimiser state and fp32 losses,
        Q values, TD targets and LayerNorm statistics (``docs/benchmarks.md`` compares the learning curves)
    :param compile_update: compile the whole update -- losses, gradients, the divergence gate, the target update and
        both Adam steps -- into one graph with ``torch.compile`` (True, or a ``torch.compile`` mode such as
        ``"max-autotune-no-cudagraphs"`` or, on a GPU, ``"reduce-overhead"`` for CUDA graphs; see
        :mod:`sb3_cfp.common.compiled_update`). The first update of each kind compiles for a minute or two once per
        machine (Inductor's caches keep the result for later processes). If compilation fails, training goes on
        eagerly with a warning
    :param action_noise: optional extra exploration noise (the references use none)
    :param replay_buffer_class: a :class:`~sb3_cfp.common.buffers.ChunkReplayBuffer` subclass (None: that class)
    :param replay_buffer_kwargs: extra keyword arguments of the replay buffer (``horizon``, ``gamma`` and
        ``offline_ratio`` are the algorithm's)
    :param optimize_memory_usage: must be False: the chunk sampler needs ``next_observations`` stored apart
    :param policy_kwargs: extra policy arguments (``net_arch`` as a list or ``dict(pi=[...], qf=[...])``,
        ``n_critics``, ...)
    :param stats_window_size: SB3 episode statistics window
    :param tensorboard_log: tensorboard log directory
    :param verbose: 0, 1 (info) or 2 (debug)
    :param seed: random seed
    :param device: torch device (on a CUDA device, TF32 matmuls are switched on for the process)
    :param _init_setup_model: build the networks at construction (SB3 ``load`` passes False)
    """

    policy: FlowPolicy
    replay_buffer: ChunkReplayBuffer
    paradigm: ClassVar[str] = "o2o"
    default_horizon: ClassVar[int] = 1
    default_flow_steps: ClassVar[int] = 10
    default_warmup_steps: ClassVar[int] = 10_000

    def __init__(
        self,
        policy: str | type[FlowPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 0,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ChunkReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
        *,
        dataset: Any = None,
        dataset_kwargs: dict[str, Any] | None = None,
        offline_steps: int = 1_000_000,
        warmup_steps: int | None = None,
        warmup_q_loss: bool = True,
        horizon: int | None = None,
        flow_steps: int | None = None,
        q_agg: str = "mean",
        offline_ratio: float | None = None,
        phase_log_interval: int = 1000,
        offline_shard_interval: int | None = None,
        divergence_guard: bool = True,
        precision: str = "fp32",
        compile_update: bool | str = False,
    ) -> None:
        self.env_id = check_env_id(env) if isinstance(env, str) else None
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
            replay_buffer_class=check_replay_buffer_class(replay_buffer_class),
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=check_no_memory_optimisation(optimize_memory_usage),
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
        self._check_no_vec_normalize()
        if not callable(learning_rate):
            check_positive_real("learning_rate", learning_rate)
        self.offline_data = DatasetRef.of(dataset, dataset_kwargs)
        self.offline_steps = check_count("offline_steps", offline_steps, 0)
        self.warmup_steps = self.default_warmup_steps if self.paradigm == "cfp" else 0
        self.set_warmup(warmup_steps, warmup_q_loss)
        self.horizon = check_count("horizon", self.default_horizon if horizon is None else horizon, 1)
        self.flow_steps = check_count("flow_steps", self.default_flow_steps if flow_steps is None else flow_steps, 1)
        self.q_agg = check_q_agg(q_agg)
        self.offline_ratio = check_offline_ratio(offline_ratio)
        self.phase_log_interval = check_count("phase_log_interval", phase_log_interval, 1)
        self.offline_shard_interval = (
            None if offline_shard_interval is None else check_count("offline_shard_interval", offline_shard_interval, 1)
        )
        self.divergence_guard = bool(divergence_guard)
        self.compile_update = compile_update if isinstance(compile_update, str) else bool(compile_update)
        self._compiled_update: Any = None
        self.offline_shard = 0
        self.policy_kwargs.update(
            horizon=self.horizon, flow_steps=self.flow_steps, q_agg=self.q_agg, precision=check_precision(precision)
        )
        warn_if_bf16_emulated(precision, self.device)
        owned = sorted({"horizon", "gamma", "offline_ratio"} & set(self.replay_buffer_kwargs))
        if owned:
            raise ValueError(
                f"set {owned} on the algorithm, not in replay_buffer_kwargs (the buffer gets them from it)"
            )
        self.replay_buffer_kwargs.update(horizon=self.horizon, gamma=self.gamma, offline_ratio=self.offline_ratio)
        self.phase_state = PhaseState(first_phase(self.paradigm, self.offline_steps))
        self._rollout_queue: ActionQueue | None = None
        self._rollout_episode_start: np.ndarray | None = None
        self._phase_callback: BaseCallback | None = None
        self._stop_requested = False
        self.last_checkpoint: str | None = None
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ setup
    def _setup_model(self) -> None:
        # SB3's ``load(path, dataset=..., dataset_kwargs=...)`` sets these as plain attributes before this call.
        dataset, dataset_kwargs = self.__dict__.pop("dataset", None), self.__dict__.pop("dataset_kwargs", None)
        if dataset is not None or dataset_kwargs:
            self.set_dataset(dataset if dataset is not None else self.offline_data, **(dataset_kwargs or {}))
        if self.replay_buffer_class is None or not issubclass(self.replay_buffer_class, ChunkReplayBuffer):
            raise TypeError("flow algorithms need a ChunkReplayBuffer (replay_buffer_class)")
        super()._setup_model()
        if self.device.type == "cuda":
            th.backends.cuda.matmul.allow_tf32 = True  # TF32 matmuls on a GPU: fp32 range, 10-bit mantissa inputs
        self.replay_buffer.seed(self.seed)
        self._create_aliases()

    def _check_no_vec_normalize(self) -> None:
        if self._vec_normalize_env is not None:
            raise ValueError(
                f"{type(self).__name__} does not support VecNormalize: the offline data fix the scale of the inputs, "
                "and a running normaliser would feed the networks differently scaled observations offline and online. "
                "Normalise the observations in the dataset and with a fixed wrapper instead"
            )

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """SB3's ``set_env``; VecNormalize is refused (see the constructor).

        :param env: the new environment
        :param force_reset: reset it before the next ``learn()``
        """
        super().set_env(env, force_reset)
        self._check_no_vec_normalize()

    def _create_aliases(self) -> None:
        self.actor_bc_flow = self.policy.actor_bc_flow
        self.actor_onestep = self.policy.actor_onestep
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target

    # ------------------------------------------------------------------ phase state
    @property
    def phase(self) -> Phase:
        """The phase the next training call runs: 'offline', 'warmup' (CFP only) or 'online'."""
        return self.phase_state.phase

    @property
    def offline_updates(self) -> int:
        """Offline updates done so far."""
        return self.phase_state.offline_updates

    @property
    def warmup_updates(self) -> int:
        """CFP warm-up updates done so far."""
        return self.phase_state.warmup_updates

    @property
    def critic_reset_done(self) -> bool:
        """CFP: whether the warm-up's fresh critic has been created."""
        return self.phase_state.critic_reset

    def set_warmup(self, steps: int | None = None, q_loss: bool | None = None) -> None:
        """Set the CFP warm-up: the one place its length and its Q-loss switch are set (the constructor, ``load``,
        :meth:`from_pretrained`, :meth:`reset_critic_and_warmup` and the phase callbacks all come here).

        :param steps: warm-up updates in all (None: unchanged); must be 0 or None for O2O
        :param q_loss: keep the actor's Q-loss during the warm-up (None: unchanged)
        :raises ValueError: for a warm-up of a conventional O2O model, or a negative count
        """
        if steps is not None:
            if self.paradigm != "cfp" and steps != 0:
                raise ValueError(
                    f"{type(self).__name__} is conventional O2O and has no warm-up phase; "
                    f"got warmup_steps={steps} (use the *_CFP variant)"
                )
            self.warmup_steps = check_count("warmup_steps", steps, 0)
        if q_loss is not None:
            self.warmup_q_loss = bool(q_loss)

    def run_phases(
        self,
        until: Phase | str = Phase.ONLINE,
        steps: int | None = None,
        callback: MaybeCallback = None,
        progress_bar: bool | None = None,
    ) -> None:
        """Run the pending offline / warm-up phases before ``until`` (:meth:`PhaseDriver.run
        <sb3_cfp.common.phases.PhaseDriver.run>`): the one driver behind :meth:`pretrain`,
        :meth:`reset_critic_and_warmup`, the phase callbacks of ``learn()``, RL Zoo and the experiments runner.

        :param until: the first phase not to run ('warmup': the offline phase only; 'online': every pending one)
        :param steps: the most updates to run now (default: all that remain)
        :param callback: callbacks that observe these updates (e.g. a
            :class:`~sb3_cfp.common.callbacks.Checkpoint`), besides those of a ``learn()`` in progress
        :param progress_bar: show a progress bar per phase (default: when ``verbose >= 1``)
        """
        outer = self._phase_callback
        if callback is not None:
            extra = self._init_callback(callback, progress_bar=False)
            self._phase_callback = extra if outer is None else CallbackList([outer, extra])
        try:
            PhaseDriver(self).run(Phase(until), steps, progress_bar)
        finally:
            self._phase_callback = outer

    # ------------------------------------------------------------------ offline data
    def set_dataset(self, dataset: Any, **dataset_kwargs: Any) -> None:
        """Set the offline data source (e.g. after ``load()`` of a model built from an in-memory dataset).

        :param dataset: an ``OfflineDataset`` or a name understood by :func:`sb3_cfp.datasets.load_dataset`
        :param dataset_kwargs: loader arguments (merged into the current ones)
        """
        kwargs = {**self.offline_data.kwargs, **dataset_kwargs} if hasattr(self, "offline_data") else dataset_kwargs
        self.offline_data = DatasetRef.of(dataset, kwargs)

    def _default_dataset_name(self) -> str | None:
        if self.env_id is not None:
            return self.env_id
        spec = self.env.get_attr("spec")[0] if self.env is not None else None
        return getattr(spec, "id", None)

    def ensure_offline_data(self) -> None:
        """Load the offline dataset into the replay buffer if it is not there yet (validated against the env).

        With ``offline_shard_interval``, only the shard in use (``offline_shard``) is loaded.
        """
        if self.replay_buffer.offline_size > 0:
            return
        shard = None if self.offline_shard_interval is None else self.offline_shard
        dataset = self.offline_data.resolve(self._default_dataset_name(), owner=type(self).__name__, shard=shard)
        check_spaces(dataset, self.observation_space, self.action_space)
        self.replay_buffer.prefill(dataset)
        if self.verbose >= 1:
            where = "" if shard is None else f" (shard {shard})"
            print(f"Loaded {len(dataset)} offline transitions from {dataset.name}{where}")

    def _rotate_shard_if_due(self) -> None:
        """Every ``offline_shard_interval`` offline updates, replace the offline data by the next shard."""
        interval = self.offline_shard_interval
        if interval is None or self.offline_updates % interval != 0:
            return
        count = self.offline_data.num_shards(self._default_dataset_name())
        if count > 1:
            self.offline_shard = (self.offline_shard + 1) % count
            self.replay_buffer.clear_offline()
            self.ensure_offline_data()

    # ------------------------------------------------------------------ phases
    def _ensure_logger(self) -> None:
        if getattr(self, "_logger", None) is None:
            self.set_logger(configure_logger(self.verbose, self.tensorboard_log, type(self).__name__, True))

    def pretrain(
        self: SelfFlowAlgorithm,
        steps: int | None = None,
        progress_bar: bool | None = None,
        callback: MaybeCallback = None,
    ) -> SelfFlowAlgorithm:
        """Run (more of) the offline phase: O2O trains actor and critic; CFP only the actor (no critic).

        :param steps: number of updates to run now (default: what remains of ``offline_steps``)
        :param progress_bar: show a progress bar (default: when ``verbose >= 1``)
        :param callback: callbacks that observe the updates (see :class:`~sb3_cfp.common.callbacks.PhaseCallback`);
            inside ``learn()`` they observe them besides its own callbacks
        """
        if self.phase is not Phase.OFFLINE:
            raise RuntimeError(f"the offline phase is over (current phase: {self.phase})")
        steps = None if steps is None else check_count("steps", steps, 1)
        self.run_phases(Phase.WARMUP, steps, callback, progress_bar)
        return self

    def extend_offline(self: SelfFlowAlgorithm, offline_steps: int) -> SelfFlowAlgorithm:
        """Raise the offline phase's budget to ``offline_steps`` updates in all, after it ended and before anything
        after it ran: the next :meth:`pretrain` (or ``learn()``) continues the offline phase from where it stopped.

        A model saved at the end of its offline phase and extended after :func:`sb3_cfp.load` (which puts back the
        saved random state) trains as a model built with the larger budget does: this is how an equal-updates
        control continues from a study's pretrained model instead of repeating its offline phase.

        :param offline_steps: offline updates in all (at least the current ``offline_steps``)
        :raises ValueError: for a smaller budget, or a learning-rate schedule (its progress depends on the budget,
            so the continued phase would not be the longer one)
        :raises RuntimeError: once the warm-up or the online phase has started
        """
        steps = check_count("offline_steps", offline_steps, 1)
        if steps < self.offline_steps:
            raise ValueError(f"offline_steps={steps} is below the current budget of {self.offline_steps} updates")
        if callable(self.learning_rate):
            raise ValueError(
                "extend_offline needs a constant learning rate: a schedule's progress depends on the offline budget"
            )
        if self.num_timesteps > 0:
            raise RuntimeError(f"the online phase has started ({self.num_timesteps} env steps)")
        self.phase_state.reopen_offline()
        self.offline_steps = steps
        PhaseDriver(self).advance()  # an equal budget leaves the phase at once
        return self

    def pretrain_bc(
        self: SelfFlowAlgorithm,
        steps: int | None = None,
        progress_bar: bool | None = None,
        callback: MaybeCallback = None,
    ) -> SelfFlowAlgorithm:
        """Critic-free pretraining (CFP offline phase): the actor's offline loss only, the critic untouched.

        The arguments are those of :meth:`pretrain`.
        """
        if self.paradigm != "cfp":
            raise RuntimeError(
                f"{type(self).__name__} is conventional O2O: its offline phase trains the critic too; use pretrain() "
                "or the *_CFP variant"
            )
        return self.pretrain(steps, progress_bar, callback)

    def reset_critic_and_warmup(
        self: SelfFlowAlgorithm,
        warmup_steps: int | None = None,
        q_loss: bool | None = None,
        progress_bar: bool | None = None,
        steps: int | None = None,
        callback: MaybeCallback = None,
    ) -> SelfFlowAlgorithm:
        """CFP warm-up: a fresh critic (and target, and critic optimiser), then actor + critic updates on D only.

        The actor's weights and optimiser state carry over from the offline phase. Called during the offline phase,
        it ends that phase early. Resuming a saved model in the middle of the warm-up continues it without a second
        reset.

        :param warmup_steps: total warm-up updates (default: ``self.warmup_steps``); 0 is allowed
        :param q_loss: include the actor's Q-loss during warm-up (default: ``self.warmup_q_loss``)
        :param progress_bar: show a progress bar (default: when ``verbose >= 1``)
        :param steps: run at most this many warm-up updates now (default: all that remain)
        :param callback: callbacks that observe the updates (see :meth:`pretrain`)
        """
        if self.paradigm != "cfp":
            raise RuntimeError(f"{type(self).__name__} is conventional O2O: it keeps its offline critic")
        if self.phase is Phase.ONLINE:
            raise RuntimeError("the warm-up is over; the model is in the online phase")
        self.set_warmup(warmup_steps, q_loss)
        steps = None if steps is None else check_count("steps", steps, 1)
        self.phase_state.skip_offline()
        self.run_phases(Phase.ONLINE, steps, callback, progress_bar)
        return self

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
        from sb3_cfp.common.callbacks import with_phase_callbacks

        check_count("total_timesteps", total_timesteps, 1)
        callbacks = with_phase_callbacks(callback, self.paradigm, progress_bar)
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
        total, callback = super()._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        if env_reset or self._rollout_episode_start is None:
            self._rollout_episode_start = np.ones(self.n_envs, dtype=bool)
        self._phase_callback, self._stop_requested = callback, False
        return total, callback

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """SB3's rollout loop; nothing is collected once a callback stopped training during offline or warm-up."""
        if self._stop_requested:
            return RolloutReturn(0, 0, continue_training=False)
        return super().collect_rollouts(
            env, callback, train_freq, replay_buffer, action_noise, learning_starts, log_interval
        )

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

    # ------------------------------------------------------------------ the objective
    def _actor_loss(
        self, batch: ChunkSamples, noise: StepNoise, q_loss: bool
    ) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """The algorithm's actor objective on a batch.

        :param batch: the minibatch
        :param noise: the update's random draws
        :param q_loss: include the Q-loss term
        """
        raise NotImplementedError

    def _losses(
        self, batch: ChunkSamples, noise: StepNoise, critic: bool, q_loss: bool
    ) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """The total loss of one update and its logged terms: what ``compile_update`` compiles (no RNG inside).

        :param batch: the minibatch
        :param noise: the update's random draws
        :param critic: include the TD loss
        :param q_loss: include the actor's Q-loss (with ``critic``)
        """
        actor_loss, info = self._actor_loss(batch, noise, q_loss=critic and q_loss)
        discount = self.gamma**self.horizon
        critic_terms = td_loss(self.policy, batch, discount, self.q_agg, noise.target) if critic else None
        return total_loss(actor_loss, info, critic_terms)

    # ------------------------------------------------------------------ the update loop
    def _gradient_step(self, batch: ChunkSamples, critic: bool, q_loss: bool) -> dict[str, th.Tensor]:
        """One update from the same pre-update parameters: both losses first, then both optimiser steps.

        The target critic is moved toward the *pre-update* critic (the references' order,
        ``seohongpark/fql@agents/fql.py``). With ``divergence_guard`` a non-finite loss or gradient norm raises
        :class:`~sb3_cfp.common.objective.DivergenceError` and the update is not applied. With ``compile_update``
        the whole update is one compiled graph (:mod:`sb3_cfp.common.compiled_update`).

        :param batch: the minibatch
        :param critic: train the critic (TD loss, target update)
        :param q_loss: include the actor's Q-loss (needs ``critic``)
        """
        noise = draw_noise(self.policy, batch.observations.shape[0], critic)
        if self.compile_update:
            info = compiled_or_none(
                lambda: self._compiled_gradient_step(batch, noise, critic, q_loss), type(self).__name__
            )
            if info is not None:
                return info
            self.compile_update, self._compiled_update = False, None
        total, info = self._losses(batch, noise, critic, q_loss)
        policy = self.policy
        policy.actor_optimizer.zero_grad(set_to_none=True)
        if critic:
            policy.critic_optimizer.zero_grad(set_to_none=True)
        total.backward()
        if self.divergence_guard:
            grad_norm = gradient_norm(policy.actor_parameters() + (list(policy.critic.parameters()) if critic else []))
            if not bool(th.isfinite(total) & th.isfinite(grad_norm)):
                self._raise_divergence(info, grad_norm=grad_norm.item())
        if critic:
            polyak_update_(list(policy.critic.parameters()), list(policy.critic_target.parameters()), self.tau)
            policy.critic_optimizer.step()
        policy.actor_optimizer.step()
        return info

    def _compiled_gradient_step(
        self, batch: ChunkSamples, noise: StepNoise, critic: bool, q_loss: bool
    ) -> dict[str, th.Tensor]:
        """The update as one compiled graph, built on first use; a refused (non-finite) update raises."""
        if self._compiled_update is None:
            mode = self.compile_update if isinstance(self.compile_update, str) else None
            self._compiled_update = CompiledUpdate(self, mode=mode, guard=self.divergence_guard)
        info = self._compiled_update(batch, noise, critic, q_loss)
        if self.divergence_guard and not bool(self._compiled_update.healthy):
            self._compiled_update.healthy.fill_(True)  # the update was not applied; a retry starts afresh
            self._raise_divergence(info, grad_norm=None)
        return info

    def _raise_divergence(self, info: dict[str, th.Tensor], grad_norm: float | None) -> None:
        """Raise the :class:`~sb3_cfp.common.objective.DivergenceError` of the update being made (not applied).

        :param info: the update's logged loss terms (the non-finite ones are named)
        :param grad_norm: the gradient norm, if known
        """
        update = self.phase_state.updates()
        where = (
            f"{self.phase} update {update + 1}"
            if self.phase is not Phase.ONLINE
            else (f"online update at env step {self.num_timesteps}")
        )
        where = f"{where} (update {self._n_updates + 1} overall)"
        raise divergence_error(type(self).__name__, where, info, grad_norm, self.last_checkpoint)

    def _phase_progress_remaining(self) -> float:
        """``progress_remaining`` of the learning-rate schedule: 1 -> 0 within each phase (SB3's own online)."""
        progress = PhaseDriver(self).progress_remaining()
        return self._current_progress_remaining if progress is None else progress

    def _apply_learning_rate(self) -> float:
        """Set every optimiser's learning rate from the schedule at the current progress; return it."""
        lr = self.lr_schedule(self._phase_progress_remaining())
        for optimizer in (self.policy.actor_optimizer, self.policy.critic_optimizer):
            update_learning_rate(optimizer, lr)
        return lr

    def _update(self, steps: int, batch_size: int) -> dict[str, list[th.Tensor]]:
        """``steps`` updates with the losses of the current phase: the one loop of offline, warm-up and online.

        Offline and warm-up updates are shown to the phase callbacks one by one
        (:func:`~sb3_cfp.common.callbacks.notify_update`); one of them returning False stops the run.

        :param steps: number of updates
        :param batch_size: minibatch size
        :return: the per-update loss terms, keyed by name
        """
        from sb3_cfp.common.callbacks import notify_update

        losses = phase_losses(self.paradigm, self.phase, self.warmup_q_loss)
        self.policy.set_training_mode(True)
        infos: dict[str, list[th.Tensor]] = defaultdict(list)
        for _ in range(steps):
            self._apply_learning_rate()
            batch = self.replay_buffer.sample(batch_size, source=losses.source)
            for key, value in self._gradient_step(batch, losses.critic, losses.q_loss).items():
                infos[key].append(value)
            self._n_updates += 1
            self.phase_state.count(1)
            if self.phase is Phase.OFFLINE:
                self._rotate_shard_if_due()
            if self.phase is not Phase.ONLINE and not notify_update(self._phase_callback):
                self._stop_requested = True
                break
        return infos

    def _notify_phase_end(self, phase: str) -> bool:
        """Tell the phase callbacks of the call in progress that ``phase`` is complete (the driver calls this, so
        that :mod:`~sb3_cfp.common.phases` need not import the callbacks).

        :param phase: 'offline' or 'warmup'
        :return: False if one of them asks to stop
        """
        from sb3_cfp.common.callbacks import notify_phase_end

        return notify_phase_end(self._phase_callback, phase)

    def _record(self, prefix: str, infos: dict[str, list[th.Tensor]]) -> None:
        for key, values in infos.items():
            self.logger.record(f"{prefix}/{key}", th.stack(values).mean().item())

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        """Online updates (called by SB3's ``learn`` loop): actor + critic on the full replay buffer."""
        if self.phase is not Phase.ONLINE:
            raise RuntimeError(f"online training called during the {self.phase} phase")
        from sb3_cfp.common.callbacks import notify_update

        self.logger.record("train/learning_rate", self._apply_learning_rate())
        self._record("train", self._update(gradient_steps, batch_size))
        if not notify_update(self._phase_callback):
            self._stop_requested = True
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("time/phase", "online")
