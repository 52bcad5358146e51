"""Diagnostics of the flow models; so far the critic-mismatch diagnostic (``docs/diagnostics.md``).

- :func:`critic_mismatch`: roll a model's policy out and compare its critic (ensemble, target, optionally a fresh
  reference critic) with the Monte-Carlo returns, with episode-bootstrap CIs and a recommendation;
- :class:`CriticMismatchCallback`: the same metrics during online fine-tuning, from the replay buffer;
- :mod:`sb3_cfp.diagnostics.core`: the pure numpy functions both use (and the toy-MDP validation,
  :mod:`sb3_cfp.diagnostics.toy`);
- ``python -m sb3_cfp.diagnostics critic-mismatch MODEL.zip --env ID``: the command line.
"""

from sb3_cfp.diagnostics.callback import CriticMismatchCallback
from sb3_cfp.diagnostics.core import (
    Estimate,
    MetricTable,
    Recommendation,
    RecommendationRule,
    bootstrap_metrics,
    discounted_returns,
    min_remaining_steps,
    pair_starts,
    recommend,
)
from sb3_cfp.diagnostics.mismatch import CriticMismatchResult, critic_mismatch, reference_policy

__all__ = [
    "CriticMismatchCallback",
    "CriticMismatchResult",
    "Estimate",
    "MetricTable",
    "Recommendation",
    "RecommendationRule",
    "bootstrap_metrics",
    "critic_mismatch",
    "discounted_returns",
    "min_remaining_steps",
    "pair_starts",
    "recommend",
    "reference_policy",
]
