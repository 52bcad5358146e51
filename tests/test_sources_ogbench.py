"""OGBench 'play' generator and singletask loader (tiny generated data; no network)."""

from __future__ import annotations

import hashlib
import shutil
import urllib.request
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ogbench")

from sb3_cfp.datasets import DatasetError, load_dataset  # noqa: E402
from sb3_cfp.sources.ogbench import facts  # noqa: E402
from sb3_cfp.sources.ogbench import generate as gen  # noqa: E402
from sb3_cfp.sources.ogbench import load as ogb  # noqa: E402
from sb3_cfp.sources.ogbench.episodes import split_sizes, write_npz_atomic  # noqa: E402

TASK2 = "cube-double-play-singletask-task2-v0"
TRAIN = "cube-double-play-v0.npz"
VAL = "cube-double-play-v0-val.npz"
EPISODE_ROWS = 201  # conftest: 2 train + 1 val episodes of 201 rows


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _raw(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


def _write_variant(src_dir: Path, dst_dir: Path, **changes: np.ndarray | None) -> Path:
    """Copy the tiny train/val files to ``dst_dir``, replacing (or, with ``None``, deleting) train keys."""
    dst_dir.mkdir(parents=True, exist_ok=True)
    arrays = _raw(src_dir / TRAIN)
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        else:
            arrays[key] = value
    np.savez_compressed(dst_dir / TRAIN, **arrays)
    shutil.copy(src_dir / VAL, dst_dir / VAL)
    return dst_dir


def _task_goals(ogbench_env_id: str) -> np.ndarray:
    """Cube goal positions of a cube singletask, read from a fresh ogbench env (independent of the loader)."""
    import gymnasium
    import ogbench.manipspace  # noqa: F401

    env = gymnasium.make(ogbench_env_id)
    env.reset(seed=0)
    goals = np.asarray(env.unwrapped.cur_task_info["goal_xyzs"], dtype=np.float64)
    env.close()
    return goals


# ---------------------------------------------------------------------------------------------------- ids


def test_parse_ids_and_domains() -> None:
    parsed = facts.parse_ogbench_id("puzzle-4x4-play-sparse-singletask-task3-v0")
    assert (parsed.domain, parsed.task, parsed.sparse_marker) == ("puzzle-4x4", 3, True)
    assert parsed.ogbench_env_id == "puzzle-4x4-singletask-task3-v0"
    default = facts.parse_ogbench_id("puzzle-4x4-play-singletask-v0")
    assert default.task is None and default.resolved_task == 4 and default.ogbench_env_id == "puzzle-4x4-singletask-v0"
    for bad in ("cube-double-play-singletask-task6-v0", "cube-single-play-singletask-task1-v0", "cube-double"):
        with pytest.raises(ValueError, match="valid domains: cube-double, cube-triple"):
            facts.parse_ogbench_id(bad)
    assert facts.domain_of("cube-double-play-singletask-task2-v0") == "cube-double"
    assert facts.domain_of("scene-singletask-task1-v0") == "scene"
    assert facts.domain_of("cube-quadruple-play-v0") == "cube-quadruple"
    with pytest.raises(ValueError, match="unknown OGBench domain"):
        facts.domain_of("cube-double-play-singletask-task9-v0")
    assert split_sizes(2) == (2, 1) and split_sizes(1000) == (1000, 100) and split_sizes(25) == (25, 2)


# ---------------------------------------------------------------------------------------------------- generator


def test_generated_files_names_keys_dtypes(ogbench_data_dir: Path) -> None:
    assert {p.name for p in ogbench_data_dir.iterdir()} == {TRAIN, VAL}  # no temp files left
    expected = {
        "observations": (np.float32, 37),
        "actions": (np.float32, 5),
        "terminals": (np.bool_, None),
        "qpos": (np.float32, 28),
        "qvel": (np.float32, 26),
    }
    for name, episodes in ((TRAIN, 2), (VAL, 1)):
        with np.load(ogbench_data_dir / name) as f:
            assert list(f.files) == list(expected)
            rows = episodes * EPISODE_ROWS
            for key, (dtype, width) in expected.items():
                assert f[key].dtype == dtype, key
                assert f[key].shape == ((rows,) if width is None else (rows, width)), key
            ends = np.flatnonzero(f["terminals"])
            assert ends.tolist() == [EPISODE_ROWS * (i + 1) - 1 for i in range(episodes)]
            assert np.all(np.abs(f["actions"]) <= 1.0)
            # The robot moves: the oracle is doing something.
            assert np.ptp(f["observations"][:, 14:17], axis=0).max() > 0.1


def test_generation_is_seeded_and_worker_independent(ogbench_data_dir: Path, tmp_path: Path) -> None:
    # Same arguments with 2 spawned workers: byte-identical files.
    result = gen.generate_play_dataset(
        "cube-double", tmp_path / "w2", num_episodes=2, max_episode_steps=201, seed=0, num_workers=2, progress=False
    )
    assert result.num_steps == 3 * EPISODE_ROWS and result.num_val_episodes == 1
    assert _sha(result.train_path) == _sha(ogbench_data_dir / TRAIN)
    assert _sha(result.val_path) == _sha(ogbench_data_dir / VAL)
    # Per-episode seeds: a shorter run with the same seed is a prefix of episode 0; another seed is not.
    reference = _raw(ogbench_data_dir / TRAIN)["observations"][:11]
    short = {}
    for seed in (0, 1):
        res = gen.generate_play_dataset(
            "cube-double", tmp_path / f"s{seed}", num_episodes=1, max_episode_steps=11, seed=seed, progress=False
        )
        short[seed] = _raw(res.train_path)["observations"]
    np.testing.assert_array_equal(short[0], reference)
    assert not np.array_equal(short[1], reference)


def test_generation_refuses_to_overwrite(ogbench_data_dir: Path) -> None:
    before = _sha(ogbench_data_dir / TRAIN)
    with pytest.raises(FileExistsError, match="overwrite=True"):
        gen.generate_play_dataset("cube-double", ogbench_data_dir, num_episodes=2, max_episode_steps=201)
    assert _sha(ogbench_data_dir / TRAIN) == before


def test_atomic_write_leaves_nothing_on_failure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    arrays = {"x": np.arange(10)}
    real_savez = np.savez_compressed
    calls = []

    def failing_savez(fh: object, **kw: np.ndarray) -> None:
        calls.append(1)
        if len(calls) == 2:  # the second file (train) fails half-way
            fh.write(b"partial")  # type: ignore[attr-defined]
            raise KeyboardInterrupt
        real_savez(fh, **kw)

    monkeypatch.setattr(np, "savez_compressed", failing_savez)
    with pytest.raises(KeyboardInterrupt):
        write_npz_atomic({tmp_path / "a-val.npz": arrays, tmp_path / "a.npz": arrays})
    assert list(tmp_path.iterdir()) == []  # neither official file nor temp files
    monkeypatch.setattr(np, "savez_compressed", real_savez)
    write_npz_atomic({tmp_path / "a-val.npz": arrays, tmp_path / "a.npz": arrays})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-val.npz", "a.npz"]
    with pytest.raises(FileExistsError):
        write_npz_atomic({tmp_path / "a.npz": arrays})
    write_npz_atomic({tmp_path / "a.npz": {"y": np.ones(3)}}, overwrite=True)
    assert _raw(tmp_path / "a.npz").keys() == {"y"}


def test_cli_generate_maps_full_env_id(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["generate", "--env", "cube-double-play-singletask-task2-v0", "--num-episodes", "1"]
    argv += ["--max-episode-steps", "11", "--out", str(tmp_path), "--no-progress"]
    assert gen.main(argv) == 0
    assert {p.name for p in tmp_path.iterdir()} == {TRAIN, VAL}
    assert " s (" in capsys.readouterr().out  # prints the time taken


def test_scene_health_check() -> None:
    qpos = np.zeros((5, 25))
    qpos[:, 14:17] = [0.4, 0.0, 0.02]
    assert gen.scene_episode_is_healthy(qpos)
    right = qpos.copy()
    right[3, 15] = 0.29
    assert not gen.scene_episode_is_healthy(right)
    left_on_table = qpos.copy()
    left_on_table[2, 15] = -0.31
    assert not gen.scene_episode_is_healthy(left_on_table)
    left_in_drawer = left_on_table.copy()
    left_in_drawer[2, 16] = 0.07
    assert gen.scene_episode_is_healthy(left_in_drawer)


# ---------------------------------------------------------------------------------------------------- loader


def test_ogbench_make_env_and_datasets_loads_generated_files(
    ogbench_data_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import ogbench

    def no_network(*args: object, **kwargs: object) -> None:
        raise AssertionError("ogbench tried to download")

    monkeypatch.setattr(urllib.request, "urlopen", no_network)
    env, train, val = ogbench.make_env_and_datasets(TASK2, dataset_dir=str(ogbench_data_dir))
    env.close()
    assert train["observations"].shape == (400, 37) and val["observations"].shape == (200, 37)
    assert set(train) == {"observations", "actions", "next_observations", "terminals", "rewards", "masks"}


def test_load_semantics(ogbench_data_dir: Path) -> None:
    raw = _raw(ogbench_data_dir / TRAIN)
    ds = ogb.load_ogbench(TASK2, dataset_dir=ogbench_data_dir)
    assert len(ds) == 400 and ds.obs_dim == 37 and ds.action_dim == 5 and ds.name == TASK2
    assert np.flatnonzero(ds.terminals).tolist() == [199, 399]
    keep = ~raw["terminals"]  # transition t <-> raw row t of its episode; the episodes' last rows are dropped
    np.testing.assert_array_equal(ds.observations, raw["observations"][keep])
    np.testing.assert_array_equal(ds.next_observations[:199], ds.observations[1:200])
    np.testing.assert_array_equal(ds.next_observations[199], raw["observations"][200])
    # Actions clipped to +-(1 - 1e-5); the raw data do reach +-1.
    assert np.abs(raw["actions"]).max() == 1.0
    np.testing.assert_array_equal(ds.actions, np.clip(raw["actions"][keep], -1 + 1e-5, 1 - 1e-5))
    assert np.abs(ds.actions).max() == np.float32(1 - 1e-5)
    unclipped = ogb.load_ogbench(TASK2, dataset_dir=ogbench_data_dir, action_clip_eps=None)
    assert np.abs(unclipped.actions).max() == 1.0
    assert ds.info["sparse"] is False and ds.info["task"] == 2 and ds.info["files"] == [str(ogbench_data_dir / TRAIN)]
    val = ogb.load_ogbench("cube-double-play-singletask-task1-v0", dataset_dir=ogbench_data_dir, split="val")
    assert len(val) == 200 and val.info["task"] == 1
    # The package-level dispatcher finds this loader.
    assert len(load_dataset(TASK2, dataset_dir=ogbench_data_dir)) == 400


def test_rewards_masks_from_success_and_sparse(ogbench_data_dir: Path, tmp_path: Path) -> None:
    goals = _task_goals("cube-double-singletask-task2-v0")
    qpos = _raw(ogbench_data_dir / TRAIN)["qpos"].copy()
    qpos[50:60, 14:17] = goals[0]  # rows 50..59: both cubes on their targets -> full success
    qpos[50:60, 21:24] = goals[1]
    qpos[100:105, 14:17] = goals[0]  # rows 100..104: one cube only
    data_dir = _write_variant(ogbench_data_dir, tmp_path / "success", qpos=qpos)

    dense = ogb.load_ogbench(TASK2, dataset_dir=data_dir)
    keep = ~_raw(data_dir / TRAIN)["terminals"]
    cube_xyz = np.stack([qpos[keep, 14:17], qpos[keep, 21:24]], axis=1)
    solved = np.linalg.norm(cube_xyz - goals[None], axis=-1) <= 0.04
    np.testing.assert_array_equal(dense.rewards, solved.sum(-1) - 2.0)
    np.testing.assert_array_equal(dense.masks, 1.0 - solved.all(-1))
    assert dense.rewards[50:60].tolist() == [0.0] * 10 and dense.masks[50:60].tolist() == [0.0] * 10
    assert dense.rewards[100:105].tolist() == [-1.0] * 5 and dense.masks[100:105].tolist() == [1.0] * 5
    assert dense.terminals.sum() == 2  # successes do not end trajectories
    assert dense.info["num_success_transitions"] == 10

    for sparse in (ogb.load_ogbench(TASK2, dataset_dir=data_dir, sparse=True),
                   ogb.load_ogbench("cube-double-play-sparse-singletask-task2-v0", dataset_dir=data_dir)):  # fmt: skip
        assert sparse.info["sparse"] is True
        np.testing.assert_array_equal(sparse.rewards, np.where(dense.rewards == 0, 0.0, -1.0))
        np.testing.assert_array_equal(sparse.masks, dense.masks)
    with pytest.raises(DatasetError, match="sparse=False"):
        ogb.load_ogbench("cube-double-play-sparse-singletask-task2-v0", dataset_dir=data_dir, sparse=False)


def test_sparse_defaults() -> None:
    assert facts.resolve_sparse(facts.parse_ogbench_id("scene-play-singletask-task2-v0"), None) is True
    assert facts.resolve_sparse(facts.parse_ogbench_id("scene-play-singletask-task2-v0"), False) is False
    assert facts.resolve_sparse(facts.parse_ogbench_id("puzzle-4x4-play-singletask-task4-v0"), None) is False
    assert facts.resolve_sparse(facts.parse_ogbench_id("puzzle-4x4-play-sparse-singletask-task4-v0"), None) is True


def test_default_dir_env_var_and_file_path(ogbench_data_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(facts.DATA_DIR.env_var, str(ogbench_data_dir))
    assert facts.DATA_DIR.resolve() == ogbench_data_dir
    assert len(ogb.load_ogbench(TASK2)) == 400
    monkeypatch.delenv(facts.DATA_DIR.env_var)
    assert facts.DATA_DIR.resolve() == Path("~/.ogbench/data").expanduser()
    as_file = ogb.load_ogbench(TASK2, dataset_dir=ogbench_data_dir / TRAIN, split="val")
    assert as_file.info["files"] == [str(ogbench_data_dir / VAL)]


def test_missing_files_give_generation_hint(ogbench_data_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(ogb.OGBenchFileNotFoundError) as info:
        ogb.load_ogbench("cube-triple-play-singletask-task1-v0", dataset_dir=ogbench_data_dir)
    message = str(info.value)
    assert str(ogbench_data_dir / "cube-triple-play-v0.npz") in message
    assert "python -m sb3_cfp.sources.ogbench generate --env cube-triple" in message
    # a cube folder may be meant for task-directed demonstrations: that generator is named too, for this very task
    assert "python -m sb3_cfp.sources.ogbench demos --env cube-triple-play-singletask-task1-v0" in message
    assert "cube-triple-play-v0-val.npz" in message
    assert isinstance(info.value, FileNotFoundError) and isinstance(info.value, DatasetError)

    only_train = tmp_path / "only_train"
    only_train.mkdir()
    shutil.copy(ogbench_data_dir / TRAIN, only_train / TRAIN)
    assert len(ogb.load_ogbench(TASK2, dataset_dir=only_train)) == 400
    with pytest.raises(ogb.OGBenchFileNotFoundError, match="cube-double-play-v0-val.npz"):
        ogb.load_ogbench(TASK2, dataset_dir=only_train, split="val")
    with pytest.raises(ogb.OGBenchFileNotFoundError, match="does-not-exist") as info:
        ogb.load_ogbench(TASK2, dataset_dir=tmp_path / "does-not-exist")
    assert "is relative" not in str(info.value)
    with pytest.raises(ogb.OGBenchFileNotFoundError) as info:
        ogb.load_ogbench("scene-play-singletask-task1-v0", dataset_dir=tmp_path / "scene")
    assert "generate --env scene" in str(info.value) and " demos " not in str(info.value)  # no oracle for scene
    with pytest.raises(DatasetError, match="unknown OGBench singletask id"):
        ogb.load_ogbench("cube-double-play-v0", dataset_dir=ogbench_data_dir)
    with pytest.raises(DatasetError, match="split must be"):
        ogb.load_ogbench(TASK2, dataset_dir=ogbench_data_dir, split="test")


def test_a_missing_relative_data_dir_names_the_working_directory(tmp_path: Path, monkeypatch) -> None:
    """Grids name their data relative to the working directory; run from elsewhere, the error says from where."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ogb.OGBenchFileNotFoundError) as info:
        ogb.load_ogbench(TASK2, dataset_dir="data/ogbench_demos/cube-double-task1")
    message = str(info.value)
    assert "'data/ogbench_demos/cube-double-task1/cube-double-play-v0.npz' is relative" in message
    assert f"under the working directory {tmp_path}" in message
    assert "python -m sb3_cfp.sources.ogbench generate" in message


@pytest.mark.parametrize(
    ("change", "pattern"),
    [
        ({"qpos": None}, r"missing key\(s\) \['qpos'\]"),
        ({"actions": np.zeros((402, 4), np.float32)}, r"'actions' has shape \(402, 4\), expected \(402, 5\)"),
        ({"observations": np.zeros((402, 40), np.float32)}, r"'observations' has shape \(402, 40\)"),
        ({"terminals": np.zeros(402, bool)}, r"last episode is incomplete"),
        ({"qpos": np.zeros((402, 28), np.int64)}, r"'qpos' has dtype int64"),
        ("nan", r"'observations' contains NaN"),
    ],
)
def test_malformed_files_are_rejected(
    ogbench_data_dir: Path, tmp_path: Path, change: dict[str, np.ndarray | None] | str, pattern: str
) -> None:
    if change == "nan":
        obs = _raw(ogbench_data_dir / TRAIN)["observations"].copy()
        obs[7, 3] = np.nan
        change = {"observations": obs}
    data_dir = _write_variant(ogbench_data_dir, tmp_path / "bad", **change)
    with pytest.raises(DatasetError, match=pattern) as info:
        ogb.load_ogbench(TASK2, dataset_dir=data_dir)
    assert str(data_dir / TRAIN) in str(info.value)


def test_truncated_file_is_rejected(ogbench_data_dir: Path, tmp_path: Path) -> None:
    data_dir = tmp_path / "truncated"
    data_dir.mkdir()
    blob = (ogbench_data_dir / TRAIN).read_bytes()
    (data_dir / TRAIN).write_bytes(blob[: len(blob) // 2])
    with pytest.raises(DatasetError, match="not a readable .npz"):
        ogb.load_ogbench(TASK2, dataset_dir=data_dir)


def test_sharded_directory(ogbench_data_dir: Path, tmp_path: Path) -> None:
    shards = tmp_path / "cube-double-play-100m-v0"
    shards.mkdir()
    for i in (0, 1):
        shutil.copy(ogbench_data_dir / TRAIN, shards / f"cube-double-play-v0-{i:03d}.npz")
    shutil.copy(ogbench_data_dir / VAL, shards / "cube-double-play-v0-000-val.npz")
    full = ogb.load_ogbench(TASK2, dataset_dir=shards)
    assert len(full) == 800 and np.flatnonzero(full.terminals).tolist() == [199, 399, 599, 799]
    assert [Path(f).name for f in full.info["files"]] == ["cube-double-play-v0-000.npz", "cube-double-play-v0-001.npz"]
    capped = ogb.load_ogbench(TASK2, dataset_dir=shards, max_transitions=300)
    assert len(capped) == 300 and capped.terminals[-1] == 1 and len(capped.info["files"]) == 1
    assert len(ogb.load_ogbench(TASK2, dataset_dir=shards, split="val")) == 200
    # A directory with another domain's official files is not a shard directory.
    with pytest.raises(ogb.OGBenchFileNotFoundError):
        ogb.load_ogbench("scene-play-singletask-task1-v0", dataset_dir=ogbench_data_dir)
    # Shards of the wrong domain are caught by the shape checks.
    with pytest.raises(DatasetError, match="'observations' has shape"):
        ogb.load_ogbench("cube-triple-play-singletask-task1-v0", dataset_dir=shards)
