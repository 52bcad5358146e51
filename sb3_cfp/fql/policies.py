"""FQL policy: BC flow ``v_theta`` + one-step policy ``mu_omega`` + critic ensemble; acts with ``mu_omega``."""

from __future__ import annotations

import torch as th

from sb3_cfp.common.policies import FlowPolicy


class FQLPolicy(FlowPolicy):
    """Acts with the one-step policy: ``a = clip(mu_omega(s, z), -1, 1)``, ``z ~ N(0, I)``.

    The same call gives the TD-target action ``a' ~ pi_omega(.|s')`` (``eq:fql_critic_loss``). With
    ``horizon > 1`` (QCFQL) the output is a flattened chunk of h actions.
    """

    def sample_chunks(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        if self.actor_onestep is None:
            raise RuntimeError("FQLPolicy needs a one-step policy (use_one_step=True)")
        noise = self.sample_noise((obs.shape[0],), deterministic)
        return self.actor_onestep(obs, noise).clamp(-1.0, 1.0)


MlpPolicy = FQLPolicy
