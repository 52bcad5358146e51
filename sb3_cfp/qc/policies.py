"""QC policy: BC flow + critic ensemble, no one-step network; acts by best-of-N (``eq:qc_candidates``)."""

from __future__ import annotations

from typing import Any

import torch as th

from sb3_cfp.common.flow import euler_integrate
from sb3_cfp.common.networks import aggregate_q
from sb3_cfp.common.policies import FlowPolicy


class QCPolicy(FlowPolicy):
    """Best-of-N action chunks: N clipped K-step flow samples, scored by the **online** critic, argmax kept.

    All ``B * N`` candidates go through the flow and the critic in one batched pass. The same call gives the
    TD-target action ``a^{i*}_{t+h}`` (``eq:qc_critic_loss``), which the target critic then evaluates.

    :param num_samples: N (paper: 32; 64 on puzzle-4x4; 16 on robomimic)
    :param kwargs: see :class:`~sb3_cfp.common.policies.FlowPolicy`
    """

    def __init__(self, *args: Any, num_samples: int = 32, **kwargs: Any) -> None:
        if int(num_samples) < 1:
            raise ValueError(f"num_samples must be >= 1, got {num_samples}")
        self.num_samples = int(num_samples)
        kwargs["use_one_step"] = False
        super().__init__(*args, **kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["num_samples"] = self.num_samples
        return data

    def best_of_n(self, obs: th.Tensor, noise: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Select among candidates ``mu_theta(s, z^i)`` (``eq:qc_selection``).

        :param obs: (B, obs_dim)
        :param noise: (B, N, D)
        :return: (chosen chunks (B, D), candidate scores (B, N))
        """
        batch, num = noise.shape[:2]
        obs_rep = obs.unsqueeze(1).expand(batch, num, obs.shape[-1])
        candidates = euler_integrate(self.actor_bc_flow, obs_rep, noise, self.flow_steps)
        scores = aggregate_q(self.critic(obs_rep, candidates), self.q_agg)
        best = scores.argmax(dim=1)
        return candidates[th.arange(batch, device=obs.device), best], scores

    def sample_chunks(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        noise = self.sample_noise((obs.shape[0], self.num_samples), deterministic)
        return self.best_of_n(obs, noise)[0]


MlpPolicy = QCPolicy
