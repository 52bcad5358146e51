"""Shared pytest setup: single-threaded numerics, headless MuJoCo, and a tiny generated OGBench dataset."""

from __future__ import annotations

import ctypes
import os

# Before numpy/torch/mujoco are imported: unpinned BLAS threads spin on small CPUs, and GLFW warns without a display.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
try:  # EGL where the machine has it (the rendering tests use it), else no renderer: MUJOCO_GL=egl without libEGL
    ctypes.CDLL("libEGL.so.1")  # makes `import mujoco` fail
except OSError:
    os.environ.setdefault("MUJOCO_GL", "disable")
else:
    os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

try:
    import torch
except ImportError:
    pass
else:
    torch.set_num_threads(1)

TINY_OGBENCH_DOMAIN = "cube-double"
TINY_OGBENCH_KWARGS: dict[str, int] = {"num_episodes": 2, "max_episode_steps": 201, "seed": 0}
"""The ``ogbench_data_dir`` files: 2 train episodes + 1 val episode of 201 rows (200 transitions each)."""


@pytest.fixture(scope="session")
def ogbench_data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory with tiny generated ``cube-double-play-v0.npz`` / ``cube-double-play-v0-val.npz`` files.

    Load them with ``load_ogbench("cube-double-play-singletask-task2-v0", dataset_dir=ogbench_data_dir)`` (any of
    task1..task5): 400 train / 200 val transitions. Generated once per session (~2 s); skipped without ogbench.
    Treat the files as read-only.
    """
    pytest.importorskip("ogbench")
    from sb3_cfp.sources.ogbench.generate import generate_play_dataset

    out = tmp_path_factory.mktemp("ogbench_data")
    generate_play_dataset(TINY_OGBENCH_DOMAIN, out_dir=out, num_workers=1, progress=False, **TINY_OGBENCH_KWARGS)
    return out
