"""Offline datasets: the :class:`OfflineDataset` record every loader returns, its validation, and the dispatch.

This layer depends on numpy only: no torch, no SB3, no simulator, and no source. The sources
(:mod:`sb3_cfp.sources`: OGBench, Robomimic, Minari) register their loaders here, and :func:`load_dataset` picks one
from a name:

- OGBench singletask ids (``cube-double-play-singletask-task2-v0``, ...);
- Robomimic ids (``lift-mh-low_dim``) or ``*.hdf5`` files in the robomimic layout;
- ``minari:<dataset_id>``;
- ``*.npz`` files holding the :class:`OfflineDataset` fields (:meth:`OfflineDataset.save_npz`).

Raw OGBench files need the task for relabelling: use the env id with ``dataset_dir=...``.
"""

from __future__ import annotations

from sb3_cfp.datasets.core import (
    ARRAY_FIELDS,
    DatasetError,
    OfflineDataset,
    check_spaces,
    clip_actions,
    load_npz,
    sparsify_rewards,
    validate_dataset,
)
from sb3_cfp.datasets.registry import DatasetRef, DatasetSource, load_dataset, register_source, registered_sources

__all__ = [
    "ARRAY_FIELDS",
    "DatasetError",
    "DatasetRef",
    "DatasetSource",
    "OfflineDataset",
    "check_spaces",
    "clip_actions",
    "load_dataset",
    "load_npz",
    "register_source",
    "registered_sources",
    "sparsify_rewards",
    "validate_dataset",
]
