"""Which files a dataset was read from, and their SHA-256 and size: the provenance a run records.

Loaders name the files they read in :attr:`~sb3_cfp.datasets.core.OfflineDataset.info` (``files`` for OGBench,
``path`` for Robomimic, Minari and ``.npz`` files); a directory stands for every file below it.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from sb3_cfp.datasets.core import OfflineDataset

DEMOS_FILE = "demos.json"
"""The file a generator of synthetic demonstrations writes beside its data files, saying what they are."""


def file_sha256(path: str | os.PathLike[str]) -> str:
    """The SHA-256 of a file's bytes, read in 1 MiB blocks.

    :param path: the file
    """
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def data_files(dataset: OfflineDataset) -> list[Path]:
    """The files ``dataset`` was read from (none for a dataset built in memory).

    :param dataset: a loaded dataset
    """
    named = dataset.info.get("files") or ([dataset.info["path"]] if dataset.info.get("path") else [])
    files: list[Path] = []
    for name in named:
        path = Path(name)
        files.extend(sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path])
    return files


def demos_metadata(paths: Iterable[str | os.PathLike[str]]) -> dict[str, Any] | None:
    """The :data:`DEMOS_FILE` beside the first of ``paths`` that has one, parsed (None: the data are not synthetic
    demonstrations, or say nothing about it).

    A run records it, so that a report can say what its data were from the record alone.

    :param paths: the data files
    """
    import json

    for path in paths:
        found = Path(path).parent / DEMOS_FILE
        if found.is_file():
            return json.loads(found.read_text())
    return None


def file_records(paths: Iterable[str | os.PathLike[str]]) -> list[dict[str, Any]]:
    """``{"path", "bytes", "sha256"}`` of each file, in the order given.

    :param paths: the files
    """
    return [{"path": str(p), "bytes": Path(p).stat().st_size, "sha256": file_sha256(p)} for p in paths]
