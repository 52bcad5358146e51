"""QCFQL-nstep policy: BC flow + chunk critic, no one-step network; acts with a short Euler flow."""

from __future__ import annotations

import torch as th

from sb3_cfp.common.flow import euler_integrate
from sb3_cfp.common.policies import FlowPolicy


class QCFQLNStepPolicy(FlowPolicy):
    """The policy is the flow itself: ``mu_theta(s, z) = clip(Euler_T(v_theta; s, z))`` with T = 4 (paper).

    :param kwargs: see :class:`~sb3_cfp.common.policies.FlowPolicy`
    """

    def sample_chunks(self, obs: th.Tensor, deterministic: bool = False, noise: th.Tensor | None = None) -> th.Tensor:
        noise = self.sample_noise((obs.shape[0],), deterministic) if noise is None else noise
        return euler_integrate(self.actor_bc_flow, obs, noise, self.flow_steps)


MlpPolicy = QCFQLNStepPolicy
