"""What both OGBench generators (the play data of :mod:`~sb3_cfp.sources.ogbench.generate`, the demonstrations
of :mod:`~sb3_cfp.sources.ogbench.demos`) share: the split sizes, the seed of each episode, the dtypes of the file
arrays, and the atomic, no-overwrite ``.npz`` writer.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_cfp.sources.ogbench.facts import SPLITS


def split_sizes(num_episodes: int) -> tuple[int, int]:
    """Number of (train, val) episodes: val is ``num_episodes // 10`` but at least 1 (an empty val file crashes
    ogbench's loader).

    :param num_episodes: number of train episodes, >= 1
    """
    if num_episodes < 1:
        raise ValueError(f"num_episodes must be >= 1, got {num_episodes}")
    return num_episodes, max(1, num_episodes // 10)


def episode_seeds(seed: int, split: str, index: int, attempt: int = 0) -> tuple[int, int]:
    """The ``(env_seed, numpy_seed)`` of one episode attempt, derived from the base seed only.

    ``env_seed`` goes to ``env.reset(seed=...)`` (scene layout, targets), ``numpy_seed`` to the global
    ``np.random`` that the oracles draw their plans and noise from.

    :param seed: base seed, >= 0
    :param split: ``"train"`` or ``"val"`` (separate streams, so the train episodes of a small set are a prefix of
        those of a larger one)
    :param index: episode index within the split
    :param attempt: redo counter (scene health check)
    """
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    state = np.random.SeedSequence([seed, SPLITS.index(split), index, attempt]).generate_state(2)
    return int(state[0]), int(state[1])


FILE_DTYPES: dict[str, Any] = {
    "observations": np.float32,
    "actions": np.float32,
    "terminals": bool,
    "qpos": np.float32,
    "qvel": np.float32,
    "button_states": np.int64,
}
"""The dtype of each array of a generated file (the official files' dtypes)."""


def write_npz_atomic(files: Mapping[Path, Mapping[str, np.ndarray]], overwrite: bool = False) -> None:
    """Write several ``.npz`` files (``np.savez_compressed``) so that none is ever half-written.

    Every file is first written to a hidden temporary file in the same directory; only when all are complete are
    they renamed into place, in the given order (put the train file last: its presence implies the val file's).

    :param files: target path -> arrays, in rename order
    :param overwrite: replace existing files; otherwise an existing target raises ``FileExistsError``
    """
    check_no_overwrite(list(files), overwrite)
    temps: dict[Path, Path] = {}
    try:
        for path, arrays in files.items():
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            temps[path] = tmp
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **arrays)
                fh.flush()
                os.fsync(fh.fileno())
        check_no_overwrite(list(files), overwrite)
        for path, tmp in temps.items():
            os.replace(tmp, path)
    finally:
        for tmp in temps.values():
            tmp.unlink(missing_ok=True)


def check_no_overwrite(paths: Sequence[Path], overwrite: bool) -> None:
    """Refuse to replace existing files unless asked to.

    :param paths: the files about to be written
    :param overwrite: allow replacing them
    :raises FileExistsError: naming the existing files and the option that allows replacing them
    """
    existing = [str(p) for p in paths if p.exists()]
    if existing and not overwrite:
        raise FileExistsError(f"refusing to overwrite existing file(s) {existing}; pass overwrite=True (--overwrite)")
