"""QC: action-chunked Q-learning with a best-of-N flow policy (arXiv:2507.07969), O2O and CFP.

The paper's Implementation appendix, paragraph "QC":

- Actor: only the BC flow loss ``L_Flow(theta)`` (eq. 3) on chunks, per-step ``valid`` mask. **No** Q-gradient
  reaches the actor ("only QC does not apply backpropagation").
- Policy: best-of-N over flow samples scored by the online critic (eqs. 15 to 17,
  :meth:`QCPolicy.best_of_n <sb3_cfp.qc.policies.QCPolicy.best_of_n>`).
- Critic (eq. 18): the shared h-step TD loss :func:`~sb3_cfp.common.objective.td_loss` with ``a^{i*}_{t+h}`` chosen
  by the online critic and valued by the target critic.

CFP (``QC_CFP``): offline, ``L_Flow`` only (eq. 30: "QC naturally shares the same training approach as CFP"); the
O2O offline phase additionally trains the critic with best-of-N targets, which CFP drops. Warm-up and online as
O2O (eqs. 31 and 32).
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from sb3_cfp.common.base import FlowOffPolicyAlgorithm, base_arguments
from sb3_cfp.common.buffers import ChunkReplayBuffer, ChunkSamples
from sb3_cfp.common.checks import check_count
from sb3_cfp.common.flow import flow_matching_loss
from sb3_cfp.common.objective import StepNoise
from sb3_cfp.common.policies import FlowPolicy
from sb3_cfp.qc.policies import QCPolicy


class QC(FlowOffPolicyAlgorithm):
    """QC (best-of-N), conventional offline-to-online.

    :param policy: 'MlpPolicy' or a :class:`~sb3_cfp.qc.policies.QCPolicy` subclass
    :param env: environment or env id
    :param num_samples: best-of-N candidates N (the paper's task-specific hyperparameters table)

    Every other argument is :class:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm`'s (default ``horizon=5``).
    """

    policy_aliases: ClassVar[dict[str, type[FlowPolicy]]] = {"MlpPolicy": QCPolicy}
    default_horizon: ClassVar[int] = 5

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
        num_samples: int = 32,
    ) -> None:
        self.num_samples = check_count("num_samples", num_samples, 1)
        policy_kwargs = {**(policy_kwargs or {}), "num_samples": self.num_samples}
        super().__init__(**base_arguments(locals()))

    def _actor_loss(
        self, batch: ChunkSamples, noise: StepNoise, q_loss: bool
    ) -> tuple[th.Tensor, dict[str, th.Tensor]]:
        """``L_Flow(theta)`` (eq. 3) on chunks, in every phase; QC's actor has no Q-term.

        :param batch: the minibatch
        :param noise: the update's random draws (``x0``, ``t`` for the flow path)
        :param q_loss: ignored: no Q-gradient reaches QC's actor
        """
        obs, actions = batch.observations, batch.actions.flatten(1)
        loss = flow_matching_loss(self.policy.actor_bc_flow, obs, actions, batch.valid, noise=noise.x0, times=noise.t)
        return loss, {"bc_flow_loss": loss.detach()}


class QC_CFP(QC):
    """QC with Critic-Free Pretraining: BC flow only offline, then a fresh critic, warm-up and online."""

    paradigm: ClassVar[str] = "cfp"
