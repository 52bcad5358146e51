"""sb3-cfp: flow-policy offline-to-online RL and Critic-Free Pretraining (CFP) for Stable-Baselines3.

Eight algorithms: {FQL, QC, QCFQL, QCFQLNStep} x {conventional O2O, ``*_CFP``} (the table is
:mod:`sb3_cfp.registry`). Importing the package registers the data sources and their gymnasium env ids
(:mod:`sb3_cfp.sources`, cheap: no simulator is imported). The algorithms (and torch) are imported on first access,
so data-generation workers that only need the sources stay light.
"""

from __future__ import annotations

import importlib
from typing import Any

import sb3_cfp.sources  # noqa: F401  (registers the dataset loaders and the env ids)
from sb3_cfp import registry
from sb3_cfp.datasets import load_dataset
from sb3_cfp.version import __version__

_LAZY: dict[str, str] = {entry.class_name: entry.module for entry in registry.ENTRIES}
_LAZY.update(
    {
        "OfflinePhase": "sb3_cfp.common.callbacks",
        "ResetCriticAndWarmup": "sb3_cfp.common.callbacks",
        "reset_critic_and_warmup": "sb3_cfp.common.callbacks",
        "Checkpoint": "sb3_cfp.common.callbacks",
        "CheckpointError": "sb3_cfp.common.checkpoints",
        "DivergenceError": "sb3_cfp.common.objective",
        "PhaseEvalCallback": "sb3_cfp.common.callbacks",
        "critic_mismatch": "sb3_cfp.diagnostics",
        "CriticMismatchCallback": "sb3_cfp.diagnostics",
        "load": "sb3_cfp.loading",
        "load_checkpoint": "sb3_cfp.loading",
    }
)


def __getattr__(name: str) -> Any:
    if name == "ALGORITHMS":
        value: Any = registry.algorithms()
    elif name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    else:
        raise AttributeError(f"module 'sb3_cfp' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY, "ALGORITHMS"])


__all__ = ["ALGORITHMS", "__version__", "load_dataset", "registry", *_LAZY]
