"""Gymnasium registration of every env id sb3-cfp provides (idempotent)."""

from __future__ import annotations

_REGISTERED = False


def register_envs() -> None:
    """Register the OGBench singletask ids and the Robomimic ids with gymnasium (safe to call twice)."""
    global _REGISTERED
    if _REGISTERED:
        return
    from sb3_cfp.envs.ogbench import register_ogbench_envs
    from sb3_cfp.envs.robomimic import register_robomimic_envs

    register_ogbench_envs()
    register_robomimic_envs()
    _REGISTERED = True
