"""Offline datasets: one loader per source, all returning :class:`~sb3_cfp.datasets.core.OfflineDataset`.

Loaders never touch torch or SB3. :func:`load_dataset` picks the loader from a name:

- OGBench singletask ids (``cube-double-play-singletask-task2-v0``, ...) -> :mod:`sb3_cfp.datasets.ogbench`
- Robomimic ids (``lift-mh-low_dim``) or ``*.hdf5`` files in the robomimic layout -> :mod:`sb3_cfp.datasets.robomimic`
- ``minari:<dataset_id>`` -> :mod:`sb3_cfp.datasets.minari`
- ``*.npz`` files holding the :class:`OfflineDataset` fields (``OfflineDataset.save_npz``) -> :func:`load_npz`

Raw OGBench files need the task for relabelling: use the env id with ``dataset_dir=...``.
"""

from __future__ import annotations

from typing import Any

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

__all__ = [
    "ARRAY_FIELDS",
    "DatasetError",
    "OfflineDataset",
    "check_spaces",
    "clip_actions",
    "load_dataset",
    "load_npz",
    "sparsify_rewards",
    "validate_dataset",
]


def load_dataset(name: str, **kwargs: Any) -> OfflineDataset:
    """Load the offline dataset that belongs to ``name`` (an env id, a dataset id or a file path).

    :param name: an OGBench singletask env id, a Robomimic id / hdf5 path, or ``minari:<dataset_id>``
    :param kwargs: forwarded to the source's loader (e.g. ``dataset_dir=...``)
    :raises DatasetError: when no loader recognises ``name`` or the loader fails
    """
    if not isinstance(name, str) or not name:
        raise DatasetError(f"dataset name must be a non-empty string, got {name!r}")
    if name.startswith("minari:"):
        from sb3_cfp.datasets import minari as minari_loader

        return minari_loader.load_minari(name[len("minari:") :], **kwargs)
    if name.endswith((".hdf5", ".h5")) or name.endswith("-low_dim"):
        from sb3_cfp.datasets import robomimic as robomimic_loader

        return robomimic_loader.load_robomimic(name, **kwargs)
    if "-singletask" in name:
        from sb3_cfp.datasets import ogbench as ogbench_loader

        return ogbench_loader.load_ogbench(name, **kwargs)
    if name.endswith(".npz"):
        try:
            return load_npz(name, **kwargs)
        except DatasetError as err:
            if "missing required key" in str(err):
                raise DatasetError(
                    f"{err}. If {name!r} is an OGBench file, load it by its env id instead (the task decides the "
                    "reward relabelling): load_dataset('<domain>-play-singletask-taskN-v0', dataset_dir=<its folder>)"
                ) from err
            raise
    raise DatasetError(
        f"no dataset loader recognises {name!r}: expected an OGBench singletask id "
        "('cube-double-play-singletask-task2-v0'), a Robomimic id ('lift-mh-low_dim') or hdf5 file, "
        "or 'minari:<dataset_id>'"
    )
