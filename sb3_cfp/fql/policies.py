"""FQL policy: BC flow ``v_theta`` + one-step policy ``mu_omega`` + critic ensemble; acts with ``mu_omega``."""

from __future__ import annotations

from typing import ClassVar

import torch as th

from sb3_cfp.common.policies import FlowPolicy


class FQLPolicy(FlowPolicy):
    """Acts with the one-step policy: ``a = clip(mu_omega(s, z), -1, 1)``, ``z ~ N(0, I)``.

    The same call gives the TD-target action ``a' ~ pi_omega(.|s')`` (the FQL critic loss). With
    ``horizon > 1`` (QCFQL) the output is a flattened chunk of h actions.
    """

    has_one_step: ClassVar[bool] = True

    def sample_chunks(self, obs: th.Tensor, deterministic: bool = False, noise: th.Tensor | None = None) -> th.Tensor:
        assert self.actor_onestep is not None
        noise = self.sample_noise((obs.shape[0],), deterministic) if noise is None else noise
        return self.actor_onestep(obs, noise).clamp(-1.0, 1.0)


MlpPolicy = FQLPolicy
