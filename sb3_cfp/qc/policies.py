"""QC policy: BC flow + critic ensemble, no one-step network; acts by best-of-N (the QC candidates and selection)."""

from __future__ import annotations

from typing import Any

import torch as th

from sb3_cfp.common.flow import euler_integrate
from sb3_cfp.common.networks import aggregate_q
from sb3_cfp.common.policies import FlowPolicy
from sb3_cfp.common.validation import check_count


class QCPolicy(FlowPolicy):
    """Best-of-N action chunks: N clipped K-step flow samples, scored by the **online** critic, argmax kept.

    All ``B * N`` candidates go through the flow and the critic in one batched pass. The same call gives the
    TD-target action ``a^{i*}_{t+h}`` (the QC critic loss), which the target critic then evaluates.

    :param num_samples: N (paper: 32; 64 on puzzle-4x4; 16 on robomimic)
    :param kwargs: see :class:`~sb3_cfp.common.policies.FlowPolicy`
    """

    def __init__(self, *args: Any, num_samples: int = 32, **kwargs: Any) -> None:
        self.num_samples = check_count("num_samples", num_samples, 1)
        super().__init__(*args, **kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["num_samples"] = self.num_samples
        return data

    def best_of_n(self, obs: th.Tensor, noise: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Select among candidates ``mu_theta(s, z^i)`` (the QC selection rule).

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
        if deterministic:  # the same N candidates' noise for every call, so the choice is a function of obs
            noise = self._fixed_noise().expand(obs.shape[0], -1, -1)
        else:
            noise = self.sample_noise((obs.shape[0], self.num_samples))
        return self.best_of_n(obs, noise)[0]

    def _fixed_noise(self) -> th.Tensor:
        """N noise draws of a generator seeded 0, shape (1, N, D), cached per device."""
        cached = getattr(self, "_fixed_noise_cache", None)
        if cached is None or cached.device != self.device:
            generator = th.Generator().manual_seed(0)
            cached = th.randn((1, self.num_samples, self.chunk_dim), generator=generator).to(self.device)
            self._fixed_noise_cache = cached
        return cached


MlpPolicy = QCPolicy
