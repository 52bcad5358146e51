"""QCFQL: FQL on action chunks (QC-FQL of arXiv:2507.07969), O2O and CFP.

The paper's Implementation appendix, paragraph "QCFQL": the objectives are FQL's on chunks
``a_t = (a_t, ..., a_{t+h-1})``, ``z ~ N(0, I_{hd})`` (the actor loss, eq. 11), with the h-step TD target
``sum_{j<h} gamma^j r_{t+j} + gamma^h Q_target(s_{t+h}, a_{t+h})`` (the critic loss, eqs. 12 and 13); the BC flow
loss is masked per chunk step, samples whose chunk crosses an episode end are dropped from the critic loss.
Everything lives in :class:`~sb3_cfp.fql.fql.FQL` and :mod:`sb3_cfp.common.objective`; this class only changes the
defaults (``horizon=5``, ``alpha=100`` as the QC reference).

CFP (``QCFQL_CFP``): offline the chunk distillation of eq. 24, plus the BC flow that it distils, no critic; warm-up
and online as O2O (eqs. 25 and 26).
"""

from __future__ import annotations

from typing import ClassVar

from sb3_cfp.common.policies import FlowPolicy
from sb3_cfp.fql.fql import FQL
from sb3_cfp.qcfql.policies import QCFQLPolicy


class QCFQL(FQL):
    """FQL with action chunks (default h = 5, alpha = 100), conventional offline-to-online."""

    policy_aliases: ClassVar[dict[str, type[FlowPolicy]]] = {"MlpPolicy": QCFQLPolicy}

    default_horizon: ClassVar[int] = 5
    default_alpha: ClassVar[float] = 100.0


class QCFQL_CFP(QCFQL):
    """QCFQL with Critic-Free Pretraining."""

    paradigm: ClassVar[str] = "cfp"
