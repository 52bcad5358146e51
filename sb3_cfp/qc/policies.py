"""QC policy: BC flow + critic ensemble, no one-step network; acts by best-of-N (the QC candidates and selection)."""

from __future__ import annotations

from typing import Any, ClassVar

import torch as th

from sb3_cfp.common.checks import check_count
from sb3_cfp.common.flow import euler_integrate
from sb3_cfp.common.networks import aggregate_q
from sb3_cfp.common.policies import FlowPolicy


class QCPolicy(FlowPolicy):
    """Best-of-N action chunks: N clipped K-step flow samples, scored by the **online** critic, argmax kept.

    The ``B * N`` candidates go through the flow and the critic batched; the observation's share of the first layer
    of both networks is computed once per state and reused over the N candidates and the K Euler steps. With
    ``best_of_n_rows`` the states are processed in blocks of about that many candidate rows, which keeps the
    activations in cache on a CPU. The same call gives the TD-target action ``a^{i*}_{t+h}`` (the QC critic loss),
    which the target critic then evaluates.

    :param num_samples: N (paper: 32; 64 on puzzle-4x4; 16 on robomimic)
    :param best_of_n_rows: candidate rows (states * N) per block of the selection; None: all in one block
    :param kwargs: see :class:`~sb3_cfp.common.policies.FlowPolicy`
    """

    acts_with_critic: ClassVar[bool] = True

    def __init__(self, *args: Any, num_samples: int = 32, best_of_n_rows: int | None = None, **kwargs: Any) -> None:
        self.num_samples = check_count("num_samples", num_samples, 1)
        self.best_of_n_rows = None if best_of_n_rows is None else check_count("best_of_n_rows", best_of_n_rows, 1)
        super().__init__(*args, **kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(num_samples=self.num_samples, best_of_n_rows=self.best_of_n_rows)
        return data

    def best_of_n(self, obs: th.Tensor, noise: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Select among candidates ``mu_theta(s, z^i)`` (the QC selection rule).

        :param obs: (B, obs_dim)
        :param noise: (B, N, D)
        :return: (chosen chunks (B, D), candidate scores (B, N))
        """
        states = obs.shape[0] if self.best_of_n_rows is None else max(1, self.best_of_n_rows // noise.shape[1])
        if states >= obs.shape[0]:
            return self._best_of_n_block(obs, noise)
        blocks = [self._best_of_n_block(obs[i : i + states], noise[i : i + states]) for i in range(0, len(obs), states)]
        return th.cat([b[0] for b in blocks]), th.cat([b[1] for b in blocks])

    def _best_of_n_block(self, obs: th.Tensor, noise: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        candidates = euler_integrate(self.actor_bc_flow, obs, noise, self.flow_steps)  # (B, N, D)
        scores = aggregate_q(self.critic.candidates(obs, candidates), self.q_agg)
        best = scores.argmax(dim=1)
        return candidates[th.arange(obs.shape[0], device=obs.device), best], scores

    @property
    def noise_shape(self) -> tuple[int, ...]:
        return (self.num_samples, self.chunk_dim)

    def target_noise(self, batch_size: int) -> th.Tensor:
        return self.sample_noise((batch_size, self.num_samples))

    def sample_chunks(self, obs: th.Tensor, deterministic: bool = False, noise: th.Tensor | None = None) -> th.Tensor:
        if noise is None and deterministic:  # the same N noise draws every call: the choice is a function of obs
            noise = self._fixed_noise().expand(obs.shape[0], -1, -1)
        elif noise is None:
            noise = self.target_noise(obs.shape[0])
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
