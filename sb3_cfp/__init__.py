"""sb3-cfp: flow-policy offline-to-online RL and Critic-Free Pretraining (CFP) for Stable-Baselines3.

Eight algorithms: {FQL, QC, QCFQL, QCFQLNStep} x {conventional O2O, ``*_CFP``}.
Importing the package registers the project's gymnasium env ids (:mod:`sb3_cfp.envs`, cheap: no simulator is
imported). The algorithms (and torch) are imported on first access, so data-generation workers that only need
:mod:`sb3_cfp.datasets` stay light.
"""

from __future__ import annotations

import importlib
from typing import Any

import sb3_cfp.envs  # noqa: F401  (gymnasium registration)
from sb3_cfp.version import __version__

_LAZY = {
    "FQL": "sb3_cfp.fql",
    "FQL_CFP": "sb3_cfp.fql",
    "QC": "sb3_cfp.qc",
    "QC_CFP": "sb3_cfp.qc",
    "QCFQL": "sb3_cfp.qcfql",
    "QCFQL_CFP": "sb3_cfp.qcfql",
    "QCFQLNStep": "sb3_cfp.qcfql_nstep",
    "QCFQLNStep_CFP": "sb3_cfp.qcfql_nstep",
    "OfflinePhase": "sb3_cfp.common.callbacks",
    "ResetCriticAndWarmup": "sb3_cfp.common.callbacks",
    "reset_critic_and_warmup": "sb3_cfp.common.callbacks",
}

ALGORITHM_NAMES = {
    "fql": "FQL",
    "fql_cfp": "FQL_CFP",
    "qc": "QC",
    "qc_cfp": "QC_CFP",
    "qcfql": "QCFQL",
    "qcfql_cfp": "QCFQL_CFP",
    "qcfql_nstep": "QCFQLNStep",
    "qcfql_nstep_cfp": "QCFQLNStep_CFP",
}
"""RL Zoo key -> class name of the eight variants."""


def __getattr__(name: str) -> Any:
    if name == "ALGORITHMS":
        globals()["ALGORITHMS"] = {key: __getattr__(cls) for key, cls in ALGORITHM_NAMES.items()}
        return globals()["ALGORITHMS"]
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'sb3_cfp' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY, "ALGORITHMS"])


__all__ = ["ALGORITHMS", "ALGORITHM_NAMES", "__version__", *_LAZY]
