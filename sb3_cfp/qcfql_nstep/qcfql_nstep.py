"""QCFQL-nstep: QCFQL without the one-step policy; the Q-gradient is backpropagated through a 4-step flow.

Actor objective (eq. 14, the paper's Implementation appendix, paragraph "QCFQL-nstep")::

    L(theta) = alpha * BC(theta) - E_{z} Q_phi(s_t, mu_theta(s_t, z)),   mu_theta = clip(Euler_4(v_theta; s_t, z))

The Q-term (:func:`~sb3_cfp.common.objective.q_term`) is differentiated through all T Euler steps into theta
(critic parameters detached). Everything else is QCFQL's: the chunked critic and the h-step TD loss (eq. 12,
:func:`~sb3_cfp.common.objective.td_loss`) with ``a_{t+h} = mu_theta(s_{t+h}, z')`` sampled without gradient.

**The BC term (an open point of the paper, decided here).** The paper writes ``||mu_theta(s_t, z) - a_t||^2`` with
``z`` independent of the dataset chunk ``a_t``. Read literally this regresses every noise sample onto the data, so
its minimiser maps all z to the conditional mean and the multimodal behaviour distribution collapses; the paper
also calls QCFQL-nstep "a similar implementation of QCFQL", whose behaviour term is the flow-matching BC flow, and
its CFP algorithm box names the offline loss "BC flow loss". We therefore default to ``bc_loss="flow_matching"``:
``BC(theta) = L_Flow(theta)`` (continuous ``t ~ U[0,1)``, target ``x_1 - x_0``, per-step ``valid`` mask). The
literal reading is available as ``bc_loss="action_mse"``: ``mean ||mu_theta(s_t, z) - a_t||^2`` with gradient
through the unrolled flow and the per-step ``valid`` mask.

CFP (``QCFQLNStep_CFP``): offline only ``alpha * BC(theta)`` (eq. 27), no critic (alpha merely rescales it);
warm-up and online as O2O with the same chunked TD loss (eqs. 28 and 29).
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_cfp.common.base import FlowOffPolicyAlgorithm, base_arguments
from sb3_cfp.common.buffers import ChunkReplayBuffer, ChunkSamples
from sb3_cfp.common.checks import check_choice, check_non_negative_real
from sb3_cfp.common.flow import euler_integrate, flow_matching_loss
from sb3_cfp.common.objective import StepNoise, q_term
from sb3_cfp.common.policies import FlowPolicy
from sb3_cfp.qcfql_nstep.policies import QCFQLNStepPolicy

BC_LOSSES = ("flow_matching", "action_mse")


class QCFQLNStep(FlowOffPolicyAlgorithm):
    """QCFQL-nstep, conventional offline-to-online (default h = 5, T = 4 flow steps, alpha = 100).

    :param policy: 'MlpPolicy' or a :class:`~sb3_cfp.qcfql_nstep.policies.QCFQLNStepPolicy` subclass
    :param env: environment or env id
    :param alpha: weight of the BC term (paper: 100 cube, 1000 puzzle, 300 scene, 10000 robomimic)
    :param bc_loss: 'flow_matching' (default) or 'action_mse' (the literal reading, see the module docstring)

    Every other argument is :class:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm`'s.
    """

    policy_aliases: ClassVar[dict[str, type[FlowPolicy]]] = {"MlpPolicy": QCFQLNStepPolicy}
    default_horizon: ClassVar[int] = 5
    default_flow_steps: ClassVar[int] = 4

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
        alpha: float = 100.0,
        bc_loss: str = "flow_matching",
    ) -> None:
        self.alpha = check_non_negative_real("alpha", alpha)
        self.bc_loss = check_choice("bc_loss", bc_loss, BC_LOSSES)
        super().__init__(**base_arguments(locals()))

    def _bc_term(self, batch: ChunkSamples, noise: StepNoise) -> th.Tensor:
        """``BC(theta)``: ``L_Flow(theta)`` (eq. 3) or the literal first term of eq. 14 (see the module docstring).

        :param batch: the minibatch
        :param noise: the update's random draws (``x0``, ``t``: the flow path, or the Euler start of ``action_mse``)
        """
        policy = self.policy
        obs, actions = batch.observations, batch.actions.flatten(1)
        if self.bc_loss == "flow_matching":
            return flow_matching_loss(
                policy.actor_bc_flow, obs, actions, valid=batch.valid, noise=noise.x0, times=noise.t
            )
        sample = euler_integrate(policy.actor_bc_flow, obs, noise.x0, policy.flow_steps)
        err = (sample - actions).pow(2).reshape(actions.shape[0], self.horizon, -1)
        return (err * batch.valid.unsqueeze(-1)).mean()

    def _actor_loss(
        self, batch: ChunkSamples, noise: StepNoise, q_loss: bool
    ) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """``alpha * BC(theta)`` plus the Q-term of eq. 14 (without it, eq. 27).

        :param batch: the minibatch
        :param noise: the update's random draws (``z``: the Euler start of the Q-term's action)
        :param q_loss: include the Q-term
        """
        policy = self.policy
        bc = self._bc_term(batch, noise)
        loss = self.alpha * bc
        info = {"bc_loss": bc.detach()}
        if q_loss:
            obs = batch.observations
            actions = euler_integrate(policy.actor_bc_flow, obs, noise.z, policy.flow_steps)  # gradient through T steps
            q_loss_term, q_info = q_term(policy.critic, obs, actions)
            loss = loss + q_loss_term
            info.update(q_info)
        return loss, info


class QCFQLNStep_CFP(QCFQLNStep):
    """QCFQL-nstep with Critic-Free Pretraining."""

    paradigm: ClassVar[str] = "cfp"
