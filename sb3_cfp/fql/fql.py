"""Flow Q-Learning (FQL, arXiv:2502.02538) in the conventional O2O paradigm, and FQL_CFP.

The paper's Implementation appendix, paragraph "Flow Q-Learning". Actor objective: the BC flow loss ``L_Flow(theta)``
(eq. 3) plus the one-step policy's loss (eq. 9)::

    L = L_Flow(theta) + alpha * E ||mu_omega(s, z) - mu_theta(s, z)||^2 - E Q_phi(s, clip(mu_omega(s, z)))

- ``mu_theta(s, z)`` is the clipped K-step Euler integration of the BC flow (eq. 4), computed without gradient: the
  distillation target is a constant.
- The Q-term (:func:`~sb3_cfp.common.objective.q_term`) uses the ensemble *mean* with the critic's parameters
  detached: its gradient reaches omega through the action only, never phi.
- ``alpha`` weighs the distillation term (the "BC coefficient" of the paper's task-specific hyperparameters table).

Critic (eq. 10): the shared h-step TD loss :func:`~sb3_cfp.common.objective.td_loss` with
``a' = clip(mu_omega(s', z'))`` (:meth:`FQLPolicy.sample_chunks <sb3_cfp.fql.policies.FQLPolicy.sample_chunks>`).

CFP (``FQL_CFP``): offline, ``L_Flow(theta) + alpha * distillation`` and no critic at all (eq. 19, i.e. eq. 7 of
section "Critic-Free Pretraining", with the BC flow loss that it distils); the warm-up (fresh critic, offline data
only) and online use the full objective (eqs. 20 to 23).
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_cfp.common.base import FlowOffPolicyAlgorithm, base_arguments
from sb3_cfp.common.buffers import ChunkReplayBuffer, ChunkSamples
from sb3_cfp.common.checks import check_non_negative_real
from sb3_cfp.common.flow import euler_integrate, flow_matching_loss
from sb3_cfp.common.objective import StepNoise, q_term
from sb3_cfp.common.policies import FlowPolicy
from sb3_cfp.fql.policies import FQLPolicy


class FQL(FlowOffPolicyAlgorithm):
    """Flow Q-Learning, conventional offline-to-online: actor and critic are trained offline and kept online.

    :param policy: 'MlpPolicy' or an :class:`~sb3_cfp.fql.policies.FQLPolicy` subclass
    :param env: environment or env id
    :param alpha: distillation weight (reference default 10; paper: 300 cube/scene, 1000 puzzle, 10000 robomimic)
    :param normalize_q_loss: divide the Q-loss by ``stopgrad(mean |Q|)`` (FQL option, off in the papers)

    Every other argument is :class:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm`'s: SB3's, in SB3's order, then
    the offline-to-online ones (keyword only).
    """

    policy_aliases: ClassVar[dict[str, type[FlowPolicy]]] = {"MlpPolicy": FQLPolicy}
    default_horizon: ClassVar[int] = 1
    default_alpha: ClassVar[float] = 10.0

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
        alpha: float | None = None,
        normalize_q_loss: bool = False,
    ) -> None:
        self.alpha = check_non_negative_real("alpha", self.default_alpha if alpha is None else alpha)
        self.normalize_q_loss = bool(normalize_q_loss)
        super().__init__(**base_arguments(locals()))

    def _actor_loss(
        self, batch: ChunkSamples, noise: StepNoise, q_loss: bool
    ) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """``L_Flow(theta)`` (eq. 3) plus ``L_pi(omega)`` (eq. 9; without its Q-term, eq. 19).

        :param batch: the minibatch
        :param noise: the update's random draws (``x0``, ``t`` for the flow path, ``z`` for the one-step policy)
        :param q_loss: include the Q-term
        """
        policy = self.policy
        flow = policy.actor_bc_flow
        obs, actions = batch.observations, batch.actions.flatten(1)
        obs_term = flow.obs_term(obs)  # the observation's share of the flow's first layer, for the loss and Euler
        bc_flow_loss = flow_matching_loss(
            flow, obs, actions, valid=batch.valid, noise=noise.x0, times=noise.t, obs_term=obs_term
        )
        with th.no_grad():
            target = euler_integrate(flow, obs, noise.z, policy.flow_steps, obs_term=obs_term.detach())
        onestep = policy.actor_onestep(obs, noise.z)
        distill_loss = (onestep - target).pow(2).mean()
        loss = bc_flow_loss + self.alpha * distill_loss
        info = {"bc_flow_loss": bc_flow_loss.detach(), "distill_loss": distill_loss.detach()}
        if q_loss:
            q_loss_term, q_info = q_term(policy.critic, obs, onestep.clamp(-1.0, 1.0), normalize=self.normalize_q_loss)
            loss = loss + q_loss_term
            info.update(q_info)
        return loss, info


class FQL_CFP(FQL):
    """FQL with Critic-Free Pretraining: BC flow + distillation offline, fresh critic + warm-up, then online.

    ``FQL_CFP("MlpPolicy", env_id, offline_steps=..., warmup_steps=...).learn(n)`` runs all three phases;
    ``pretrain_bc()`` and the :func:`~sb3_cfp.common.callbacks.reset_critic_and_warmup` callback run them by hand.
    """

    paradigm: ClassVar[str] = "cfp"
