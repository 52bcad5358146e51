"""Diagnostics of the flow models; so far the critic-mismatch diagnostic (``docs/diagnostics.md``).

- :func:`critic_mismatch`: roll a model's policy out and compare its critic (ensemble, target, optionally a fresh
  reference critic) with the Monte-Carlo returns, with episode-bootstrap CIs and a recommendation;
- :class:`CriticMismatchCallback`: the same metrics during online fine-tuning, from the replay buffer;
- :mod:`sb3_cfp.diagnostics.core`: the pure numpy functions both use (and the toy-MDP validation,
  :mod:`sb3_cfp.diagnostics.toy`);
- ``python -m sb3_cfp.diagnostics critic-mismatch MODEL.zip --env ID``: the command line.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOMES: dict[str, str] = {
    "CriticMismatchCallback": "callback",
    "CriticMismatchResult": "mismatch",
    "Estimate": "core",
    "MetricTable": "core",
    "Recommendation": "core",
    "RecommendationRule": "core",
    "bootstrap_metrics": "core",
    "critic_mismatch": "mismatch",
    "discounted_returns": "core",
    "min_remaining_steps": "core",
    "pair_starts": "core",
    "recommend": "core",
    "reference_policy": "mismatch",
}
"""Where each public name lives. They are imported on first use (PEP 562), so that ``python -m
sb3_cfp.diagnostics --help`` does not import torch."""


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOMES))


__all__ = sorted(_HOMES)
