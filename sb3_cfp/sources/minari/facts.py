"""Facts about local Minari datasets: the ``minari:`` name prefix, the data directory and id resolution.

A Minari dataset ``<namespace>/<name>-v<N>`` lives in ``<root>/<namespace>/<name>-v<N>/data/`` (``main_data.hdf5`` and
``metadata.json``), where ``<root>`` is ``dataset_dir``, else ``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``
(Minari's own default). Nothing here contacts the remote. This module imports neither minari nor h5py.
"""

from __future__ import annotations

import os
import re

from sb3_cfp.datasets.core import DatasetError
from sb3_cfp.sources.data_dir import DataDirectory

DATA_DIR = DataDirectory(env_var="MINARI_DATASETS_PATH", default="~/.minari/datasets")
"""The local Minari root (Minari's own variable and default)."""

PREFIX = "minari:"
"""Dataset names ``minari:<dataset_id>`` select this source."""

_VERSION_RE = re.compile(r"-v(\d+)$")


def claims(name: str) -> bool:
    """Whether a dataset name is meant for the Minari loader (``minari:<dataset_id>``).

    :param name: a dataset name
    """
    return name.startswith(PREFIX)


def list_local_minari_datasets(dataset_dir: str | os.PathLike[str] | None = None) -> list[str]:
    """Ids of the datasets under the local root (directories holding ``data/metadata.json``), sorted.

    :param dataset_dir: root directory (default :data:`DATA_DIR`)
    """
    root = DATA_DIR.resolve(dataset_dir)
    found: list[str] = []
    if not os.path.isdir(root):
        return found
    for current, dirs, _files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        if os.path.isfile(os.path.join(current, "data", "metadata.json")):
            found.append(os.path.relpath(current, root).replace(os.sep, "/"))
            dirs[:] = []
    return sorted(found)


def resolve_minari_dataset(dataset_id: str, dataset_dir: str | os.PathLike[str] | None = None) -> tuple[str, str]:
    """The local ``(dataset_id, data directory)`` of a dataset id; without ``-vN``, the highest local version.

    :param dataset_id: e.g. ``sb3_cfp/pointmaze-umaze/scripted-v0`` or ``D4RL/door/human-v2``
    :param dataset_dir: root directory (default :data:`DATA_DIR`)
    :raises DatasetError: when the dataset is not local (the message lists the local datasets)
    """
    if not dataset_id or dataset_id.startswith("/") or ".." in dataset_id.split("/"):
        raise DatasetError(f"invalid Minari dataset id {dataset_id!r}")
    root = DATA_DIR.resolve(dataset_dir)
    local = list_local_minari_datasets(root)
    resolved = dataset_id
    if _VERSION_RE.search(dataset_id) is None:
        versions = [
            (int(m.group(1)), d)
            for d in local
            if d.startswith(dataset_id + "-v") and (m := _VERSION_RE.search(d)) and d[: m.start()] == dataset_id
        ]
        if versions:
            resolved = max(versions)[1]
    data_path = os.path.join(root, *resolved.split("/"), "data")
    if not os.path.isfile(os.path.join(data_path, "metadata.json")):
        shown = ", ".join(local[:30]) + (" ..." if len(local) > 30 else "") if local else "none"
        raise DatasetError(
            f"Minari dataset {dataset_id!r} is not available locally under {str(root)!r} (local datasets: {shown}). "
            f"sb3_cfp never downloads: run 'minari download {dataset_id}' where there is network access and copy "
            f"the dataset directory into {str(root)!r}, or pass dataset_dir=... / set ${DATA_DIR.env_var} to the root "
            "that holds it"
        )
    return resolved, data_path
