"""The policy shared by all flow algorithms: it owns every network and optimiser, and executes chunks.

Each algorithm's ``policies.py`` subclasses :class:`FlowPolicy` to say whether it owns a one-step policy
(:attr:`FlowPolicy.has_one_step`) and how it turns an observation into an action chunk
(:meth:`FlowPolicy.sample_chunks`); that same method provides the TD-target action ``a' ~ pi(.|s_{t+h})`` in every
algorithm.
"""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule

from sb3_cfp.common.checks import check_count, check_q_agg, user_stacklevel
from sb3_cfp.common.chunking import ActionQueue
from sb3_cfp.common.flow import OneStepPolicy, VelocityField
from sb3_cfp.common.networks import CriticEnsemble
from sb3_cfp.common.precision import check_precision

DEFAULT_ARCH = [512, 512, 512, 512]

_SAVED_ARGUMENTS: tuple[str, ...] = (
    "net_arch", "critic_arch", "n_critics", "horizon", "flow_steps", "q_agg", "actor_layer_norm", "critic_layer_norm",
    "precision", "optimizer_class", "optimizer_kwargs",
)  # fmt: skip
"""Constructor arguments saved with the policy (SB3 rebuilds it from them when loading)."""


def _widths(name: str, value: object) -> list[int]:
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"{name} must be a non-empty list of hidden widths, got {value!r}")
    return [check_count(f"{name} width", width, 1) for width in value]


def split_net_arch(
    net_arch: list[int] | dict[str, list[int]] | None, critic_arch: list[int] | None = None
) -> tuple[list[int], list[int]]:
    """``(actor widths, critic widths)`` from a list (both) or SB3's ``dict(pi=[...], qf=[...])``.

    :param net_arch: a list, a dict with keys ``pi`` and/or ``qf``, or None (4 x 512)
    :param critic_arch: the critic's widths given apart (only with a list ``net_arch``)
    :raises ValueError: for unknown keys, empty or non-positive widths, or both a dict and ``critic_arch``
    """
    if isinstance(net_arch, dict):
        unknown = sorted(set(net_arch) - {"pi", "qf"})
        if unknown:
            raise ValueError(f"net_arch dict takes the keys 'pi' (actors) and 'qf' (critic), got {unknown}")
        if critic_arch is not None:
            raise ValueError("pass the critic's widths either as net_arch=dict(qf=...) or as critic_arch, not both")
        actor = _widths("net_arch['pi']", net_arch.get("pi", DEFAULT_ARCH))
        return actor, _widths("net_arch['qf']", net_arch.get("qf", actor))
    actor = _widths("net_arch", DEFAULT_ARCH if net_arch is None else net_arch)
    return actor, _widths("critic_arch", actor if critic_arch is None else critic_arch)


class DeterministicActionWarning(UserWarning):
    """``predict(deterministic=True)`` on a flow policy: a different policy from the one the paper evaluates.

    Silence it with ``warnings.simplefilter("ignore", DeterministicActionWarning)`` where the deterministic policy is
    what you want.
    """


DETERMINISTIC_MESSAGE = (
    "predict(deterministic=True) acts with zero flow noise (QC: best of a fixed set of N noise draws), which is not "
    "the policy the paper evaluates: its protocol samples the noise. SB3's evaluate_policy and EvalCallback pass "
    "deterministic=True by default, and RL Zoo's enjoy unless --stochastic; pass deterministic=False (enjoy "
    "--stochastic) to score the paper's policy. Training and the library's own evaluations are unaffected."
)
"""The text of the one-time :class:`DeterministicActionWarning`."""


class FlowPolicy(BasePolicy):
    """Flow actor(s) + critic ensemble + target critic, with open-loop chunk execution in :meth:`predict`.

    :param observation_space: flat Box observation space
    :param action_space: Box action space of one primitive action (A dims)
    :param lr_schedule: learning-rate schedule (one value for actor and critic, as in the references)
    :param net_arch: hidden widths: a list for every network (reference: 4 x 512), or SB3's
        ``dict(pi=[...], qf=[...])`` for the actor networks (BC flow, one-step policy) and the critic apart
    :param critic_arch: hidden widths of the critic (default: ``net_arch``); not together with a ``dict`` net_arch
    :param n_critics: critic ensemble size E
    :param horizon: action chunk length h (the networks see ``D = h * A`` action dims)
    :param flow_steps: Euler steps K of the BC flow
    :param q_agg: how target values (and best-of-N scores) aggregate the ensemble: 'mean' or 'min'
    :param actor_layer_norm: LayerNorm in actor hidden layers (reference: off)
    :param critic_layer_norm: LayerNorm in critic hidden layers (reference: on)
    :param precision: 'fp32', or 'bf16' matmuls with fp32 master weights (see :mod:`sb3_cfp.common.precision`)
    :param optimizer_class: optimiser class (Adam)
    :param optimizer_kwargs: extra optimiser arguments (default for Adam on fp32 parameters: ``fused=True``, the
        single-kernel implementation; pass ``fused=False`` for PyTorch's default)
    """

    has_one_step: ClassVar[bool] = False
    """Whether the policy owns a one-step policy ``mu_omega`` (FQL, QCFQL) besides the BC flow."""

    acts_with_critic: ClassVar[bool] = False
    """Whether acting reads the critic (QC's best-of-N selection): then a critic reset changes the behaviour."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        critic_arch: list[int] | None = None,
        n_critics: int = 2,
        horizon: int = 1,
        flow_steps: int = 10,
        q_agg: str = "mean",
        actor_layer_norm: bool = False,
        critic_layer_norm: bool = True,
        precision: str = "fp32",
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=True,
        )
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise TypeError(f"flow policies need a flat Box observation space, got {observation_space}")
        if not isinstance(action_space, spaces.Box) or len(action_space.shape) != 1:
            raise TypeError(f"flow policies need a flat Box action space, got {action_space}")
        self.net_arch, self.critic_arch = split_net_arch(net_arch, critic_arch)
        self.n_critics = check_count("n_critics", n_critics, 1)
        self.horizon = check_count("horizon", horizon, 1)
        self.flow_steps = check_count("flow_steps", flow_steps, 1)
        self.q_agg = check_q_agg(q_agg)
        self.actor_layer_norm = actor_layer_norm
        self.critic_layer_norm = critic_layer_norm
        self.precision = check_precision(precision)
        if optimizer_class is th.optim.Adam and "fused" not in self.optimizer_kwargs:
            self.optimizer_kwargs = {**self.optimizer_kwargs, "fused": True}
        self._warned_no_state = False
        self._warned_deterministic = False
        self.obs_dim = int(observation_space.shape[0])
        self.primitive_action_dim = int(action_space.shape[0])
        self.chunk_dim = self.horizon * self.primitive_action_dim
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.actor_bc_flow = VelocityField(self.obs_dim, self.chunk_dim, self.net_arch, self.actor_layer_norm)
        self.actor_onestep = (
            OneStepPolicy(self.obs_dim, self.chunk_dim, self.net_arch, self.actor_layer_norm)
            if self.has_one_step
            else None
        )
        self.critic = self._make_critic()
        self.critic_target = self._make_critic()
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        for network in (self.actor_bc_flow, self.actor_onestep, self.critic, self.critic_target):
            if network is not None:
                network.precision = self.precision
        self.actor_optimizer = self.optimizer_class(self.actor_parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
        self.critic_optimizer = self.optimizer_class(
            self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _make_critic(self) -> CriticEnsemble:
        return CriticEnsemble(self.obs_dim, self.chunk_dim, self.critic_arch, self.n_critics, self.critic_layer_norm)

    def actor_parameters(self) -> list[th.nn.Parameter]:
        """Parameters of the BC flow (theta) and, if owned, the one-step policy (omega)."""
        params = list(self.actor_bc_flow.parameters())
        if self.actor_onestep is not None:
            params += list(self.actor_onestep.parameters())
        return params

    def reset_critic(self, lr: float | None = None) -> None:
        """Re-initialise critic and target from scratch and give the critic a fresh optimiser (CFP warm-up start).

        Modules are re-initialised in place, so references to ``policy.critic`` stay valid.

        :param lr: learning rate of the new optimiser (default: the current one)
        """
        lr = self.critic_optimizer.param_groups[0]["lr"] if lr is None else lr
        self.critic.reset_parameters()
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_optimizer = self.optimizer_class(self.critic.parameters(), lr=lr, **self.optimizer_kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update({name: getattr(self, name) for name in _SAVED_ARGUMENTS})
        data["lr_schedule"] = self._dummy_schedule
        return data

    # ------------------------------------------------------------------ acting
    def sample_noise(self, batch_shape: tuple[int, ...], deterministic: bool = False) -> th.Tensor:
        """Policy noise z ~ N(0, I_D); ``deterministic``: z = 0, so the same observation gives the same action.

        :param batch_shape: leading dims, e.g. ``(B,)``
        :param deterministic: return zeros
        """
        shape = (*batch_shape, self.chunk_dim)
        if deterministic:
            return th.zeros(shape, device=self.device)
        return th.randn(shape, device=self.device)

    @property
    def noise_shape(self) -> tuple[int, ...]:
        """The shape of one state's policy noise: ``(D,)`` (QC: ``(N, D)``), as :meth:`target_noise` draws it."""
        return (self.chunk_dim,)

    def target_noise(self, batch_size: int) -> th.Tensor:
        """The noise :meth:`sample_chunks` consumes for ``batch_size`` states: (B, D) (QC: (B, N, D)).

        :param batch_size: B
        """
        return self.sample_noise((batch_size,))

    def sample_chunks(self, obs: th.Tensor, deterministic: bool = False, noise: th.Tensor | None = None) -> th.Tensor:
        """Action chunks for a batch of observations, in [-1, 1], shape (B, h * A). Algorithm specific.

        :param obs: (B, obs_dim)
        :param deterministic: see :meth:`predict`
        :param noise: the noise to use (:meth:`target_noise`'s shape), e.g. drawn ahead by an update; None draws it
        """
        raise NotImplementedError

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        chunks = self.sample_chunks(observation, deterministic)  # type: ignore[arg-type]
        return chunks[:, : self.primitive_action_dim]

    def predict(  # type: ignore[override]
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: ActionQueue | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, ActionQueue | None]:
        """Next primitive action for each env; with ``horizon > 1`` the chunk queue travels in ``state``.

        Chunks run open loop when the caller passes the returned ``state`` back (and ``episode_start``), as
        training, SB3's ``evaluate_policy`` / ``EvalCallback`` and RL Zoo's ``enjoy`` do. Without ``state`` (and
        ``episode_start``) every call samples a new chunk and returns its first action (closed loop), with a
        one-time warning: that differs from how the policy was trained to act.

        :param observation: observation(s)
        :param state: the :class:`ActionQueue` returned by the previous call (None at the start)
        :param episode_start: (n_envs,) booleans; resets those envs' queues
        :param deterministic: the same action for the same observation (z = 0; QC scores a fixed set of N noise
            draws). The paper's evaluation protocol is stochastic (``deterministic=False``); True warns once per
            policy (:class:`DeterministicActionWarning`), since SB3's ``evaluate_policy`` / ``EvalCallback`` and
            RL Zoo's ``enjoy`` pass it by default
        :return: (actions in the env's bounds, new state; None when ``horizon == 1``)
        """
        if deterministic and not self._warned_deterministic:
            warnings.warn(DETERMINISTIC_MESSAGE, DeterministicActionWarning, stacklevel=user_stacklevel())
            self._warned_deterministic = True
        self.set_training_mode(False)
        obs_tensor, vectorized_env = self.obs_to_tensor(observation)
        obs_tensor = obs_tensor.float()  # e.g. OGBench declares float64 observations; the networks are float32
        n_envs = obs_tensor.shape[0]
        if self.horizon > 1 and state is None and episode_start is None and not self._warned_no_state:
            warnings.warn(
                f"{type(self).__name__}.predict() without state: a new chunk of {self.horizon} actions is sampled at "
                "every call and only its first action is used (closed loop), while training executes chunks open "
                "loop. Pass state=<returned state> and episode_start=<dones> to execute chunks open loop.",
                stacklevel=user_stacklevel(),
            )
            self._warned_no_state = True
        if self.horizon == 1:
            with th.no_grad():
                scaled = self.sample_chunks(obs_tensor, deterministic).cpu().numpy()
            queue = None
        else:
            queue = (
                ActionQueue.empty(n_envs, self.horizon, self.primitive_action_dim) if state is None else state.copy()
            )
            if queue.n_envs != n_envs:
                raise ValueError(f"action queue holds {queue.n_envs} envs but {n_envs} observations were given")
            queue.reset(episode_start)
            need = queue.needs_chunk()
            if need.any():
                with th.no_grad():
                    chunks = self.sample_chunks(obs_tensor[th.as_tensor(need, device=obs_tensor.device)], deterministic)
                queue.push(need, chunks.cpu().numpy().reshape(-1, self.horizon, self.primitive_action_dim))
            scaled = queue.pop()
        actions = self.unscale_action(scaled.astype(np.float32))
        if not vectorized_env:
            actions = actions.squeeze(axis=0)
        return actions, queue
