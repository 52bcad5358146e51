"""Task-directed OGBench cube demonstrations (sb3_cfp.sources.ogbench.demos): files, semantics, seeding, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ogbench")

from sb3_cfp.sources.ogbench import demos  # noqa: E402
from sb3_cfp.sources.ogbench import generate as gen  # noqa: E402
from sb3_cfp.sources.ogbench import load as ogb  # noqa: E402
from sb3_cfp.sources.ogbench.episodes import episode_seeds  # noqa: E402

TASK1 = "cube-double-play-singletask-task1-v0"
TRAIN = "cube-double-play-v0.npz"
VAL = "cube-double-play-v0-val.npz"


def _raw(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


@pytest.fixture(scope="module")
def demo_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demos")
    demos.generate_task_demos(TASK1, out, num_episodes=3, noise=0.1, seed=0, progress=False)
    return out


def test_farthest_cube_is_moved_first() -> None:
    blocks = np.array([[0.4, 0.0, 0.02], [0.5, 0.1, 0.02]])
    goals = np.array([[0.4, 0.01, 0.02], [0.3, -0.1, 0.02]])
    assert demos.farthest_cube(blocks, goals) == 1
    assert demos.farthest_cube(blocks[::-1], goals[::-1]) == 0


def test_demos_solve_the_task_and_the_loader_sees_the_goal(demo_dir: Path) -> None:
    assert {p.name for p in demo_dir.iterdir()} == {TRAIN, VAL, demos.METADATA_FILE}
    meta = json.loads((demo_dir / demos.METADATA_FILE).read_text())
    assert meta["env_id"] == TASK1 and meta["noise"] == 0.1 and "synthetic" in meta["kind"]
    # At noise 0.1 the oracle solves task 1 (100 of 100 when measured); a broken target choice solves none.
    assert (meta["train_episodes"], meta["train_successes"]) == (3, 3)
    raw = _raw(demo_dir / TRAIN)
    assert meta["rows"]["train"] == len(raw["terminals"])
    ends = np.flatnonzero(raw["terminals"])
    assert len(ends) == 3 and ends[-1] == len(raw["terminals"]) - 1
    lengths = np.diff(np.concatenate([[-1], ends]))
    assert np.all((lengths > 20) & (lengths < 500))  # the oracle's plan, not the time limit
    ds = ogb.load_ogbench(TASK1, dataset_dir=demo_dir)
    assert len(ds) == len(raw["terminals"]) - 3 and ds.obs_dim == 37
    # Each episode goes on until the arm has left the placed cube: solved states (reward 0, mask 0) are in the data,
    # and every episode's last transition is one of them.
    assert ds.info["num_success_transitions"] > 0
    last = np.flatnonzero(ds.terminals)
    assert last.tolist() == (ends - np.arange(1, 4)).tolist()
    assert np.all(ds.masks[last] == 0.0) and np.all(ds.rewards[last] == 0.0)
    assert ds.masks[0] == 1.0  # the first state is not solved


def test_demos_are_seeded(demo_dir: Path, tmp_path: Path) -> None:
    collector = demos.TaskDemoCollector(TASK1, noise=0.1)
    try:
        first, _ = collector.rollout(*episode_seeds(0, "train", 0))
        again, _ = collector.rollout(*episode_seeds(0, "train", 0))
        other, _ = collector.rollout(*episode_seeds(1, "train", 0))
    finally:
        collector.close()
    for key in first:
        np.testing.assert_array_equal(first[key], again[key])
    assert first["actions"].shape != other["actions"].shape or not np.array_equal(first["actions"], other["actions"])
    stored = _raw(demo_dir / TRAIN)
    np.testing.assert_array_equal(stored["actions"][: len(first["actions"])], first["actions"])


def test_bad_arguments_are_errors_and_nothing_is_overwritten(demo_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="cube domains"):
        demos.TaskDemoCollector("scene-play-singletask-task1-v0", noise=0.1)
    with pytest.raises(ValueError, match="noise must be >= 0"):
        demos.TaskDemoCollector(TASK1, noise=-0.1)
    with pytest.raises(ValueError, match="seed must be >= 0"):
        demos.generate_task_demos(TASK1, tmp_path, num_episodes=1, seed=-1, progress=False)
    before = (demo_dir / TRAIN).read_bytes()
    with pytest.raises(FileExistsError, match="overwrite"):
        demos.generate_task_demos(TASK1, demo_dir, num_episodes=1, progress=False)
    assert (demo_dir / TRAIN).read_bytes() == before


def test_cli_demos(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["demos", "--env", TASK1, "--num-episodes", "1", "--noise", "0.1", "--out", str(tmp_path), "--no-progress"]
    assert gen.main(argv) == 0
    assert {p.name for p in tmp_path.iterdir()} == {TRAIN, VAL, demos.METADATA_FILE}
    assert "1 solved" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        gen.main(
            ["demos", "--env", "puzzle-4x4-play-singletask-task1-v0", "--num-episodes", "1", "--out", str(tmp_path)]
        )
    assert "cube domains" in capsys.readouterr().err
