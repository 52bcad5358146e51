"""QCFQL policy: the FQL networks on flattened chunks (BC flow, one-step chunk policy, chunk critic)."""

from __future__ import annotations

from sb3_cfp.fql.policies import FQLPolicy


class QCFQLPolicy(FQLPolicy):
    """Acts with ``clip(mu_omega(s, z))``, ``z ~ N(0, I_{hd})``, and executes the chunk open loop."""


MlpPolicy = QCFQLPolicy
