"""Local Minari datasets (hdf5 backend, created here on PointMaze): loader round trip, errors, env, algorithms."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

minari = pytest.importorskip("minari")
gymnasium_robotics = pytest.importorskip("gymnasium_robotics")

import gymnasium as gym  # noqa: E402
import h5py  # noqa: E402
from minari.data_collector import EpisodeBuffer  # noqa: E402

from sb3_cfp.datasets import DatasetError, load_dataset  # noqa: E402
from sb3_cfp.sources.minari import facts  # noqa: E402
from sb3_cfp.sources.minari import load as mn  # noqa: E402
from sb3_cfp.sources.minari.env import make_minari_env  # noqa: E402

gym.register_envs(gymnasium_robotics)

# minari asks for author/description/... metadata of every new dataset: irrelevant for these throw-away datasets
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning:minari.utils")

DATASET_ID = "test/pointmaze/random-v0"
LENGTHS = (12, 7, 9)  # episode 1 terminates early; 0 and 2 are truncated
KEYS_SORTED = ("achieved_goal", "desired_goal", "observation")  # gymnasium's Dict order (sorted keys)


def _pointmaze() -> gym.Env:
    return gym.make("PointMaze_UMaze-v3", continuing_task=False)


def _episodes(env: gym.Env, seed: int = 0) -> list[EpisodeBuffer]:
    """Random-action episodes of LENGTHS steps; flags hand-set (terminated at the end of episode 1 only)."""
    rng = np.random.default_rng(seed)
    buffers = []
    for i, length in enumerate(LENGTHS):
        obs, _ = env.reset(seed=seed + i)
        observations = {k: [v] for k, v in obs.items()}
        actions = rng.uniform(-1.0, 1.0, size=(length, 2)).astype(np.float32)
        actions[0, 0] = 1.0  # on the bound: clipped by the loader
        rewards = rng.normal(size=length)
        for action in actions:
            obs, *_ = env.step(action)
            for k, v in obs.items():
                observations[k].append(v)
        terminations = np.zeros(length, dtype=bool)
        truncations = np.zeros(length, dtype=bool)
        (terminations if i == 1 else truncations)[-1] = True
        buffers.append(
            EpisodeBuffer(
                id=i,
                seed=seed + i,
                observations={k: np.asarray(v) for k, v in observations.items()},
                actions=actions,
                rewards=rewards,
                terminations=terminations,
                truncations=truncations,
                infos={},
            )
        )
    return buffers


@pytest.fixture(scope="module")
def written() -> list[EpisodeBuffer]:
    env = _pointmaze()
    buffers = _episodes(env)
    env.close()
    return buffers


@pytest.fixture(scope="module")
def minari_root(tmp_path_factory: pytest.TempPathFactory, written: list[EpisodeBuffer]) -> Path:
    root = tmp_path_factory.mktemp("minari")
    env = _pointmaze()
    mn.write_minari_dataset(DATASET_ID, written, env, dataset_dir=root, algorithm_name="random")
    env.close()
    return root


def _copy_dataset(src_root: Path, dst_root: Path, dataset_id: str = DATASET_ID) -> Path:
    import shutil

    src = src_root.joinpath(*dataset_id.split("/"))
    dst = dst_root.joinpath(*dataset_id.split("/"))
    shutil.copytree(src, dst)
    return dst / "data" / "main_data.hdf5"


def test_round_trip_equals_written_arrays(minari_root: Path, written: list[EpisodeBuffer]) -> None:
    ds = mn.load_minari(DATASET_ID, dataset_dir=minari_root)
    assert ds.name == f"minari:{DATASET_ID}" and ds.info["env_checked"] is True
    assert len(ds) == sum(LENGTHS) and ds.obs_dim == 8 and ds.action_dim == 2
    flat = [np.concatenate([b.observations[k] for k in KEYS_SORTED], axis=1) for b in written]
    np.testing.assert_allclose(ds.observations, np.concatenate([f[:-1] for f in flat]), atol=1e-6)
    np.testing.assert_allclose(ds.next_observations, np.concatenate([f[1:] for f in flat]), atol=1e-6)
    actions = np.concatenate([b.actions for b in written])
    np.testing.assert_allclose(ds.actions, np.clip(actions, -1 + 1e-5, 1 - 1e-5), atol=1e-7)
    np.testing.assert_allclose(ds.rewards, np.concatenate([b.rewards for b in written]), atol=1e-6)
    ends = np.cumsum(LENGTHS) - 1
    terminals = np.zeros(len(ds))
    terminals[ends] = 1.0
    np.testing.assert_array_equal(ds.terminals, terminals)
    masks = np.ones(len(ds))
    masks[ends[1]] = 0.0  # only the terminated episode cuts the bootstrap; truncation keeps it
    np.testing.assert_array_equal(ds.masks, masks)


def test_dispatch_version_resolution_and_env_variable(minari_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ds = load_dataset("minari:test/pointmaze/random", dataset_dir=minari_root, reward_shift=-1.0, action_clip_eps=None)
    assert ds.info["dataset_id"] == DATASET_ID and ds.actions.max() == 1.0
    raw = mn.load_minari(DATASET_ID, dataset_dir=minari_root)
    np.testing.assert_allclose(ds.rewards, raw.rewards - 1.0, atol=1e-6)
    monkeypatch.setenv(facts.DATA_DIR.env_var, str(minari_root))
    assert facts.list_local_minari_datasets() == [DATASET_ID]
    assert len(load_dataset(f"minari:{DATASET_ID}")) == sum(LENGTHS)


def test_relative_dataset_dir(written: list[EpisodeBuffer], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    env = _pointmaze()
    mn.write_minari_dataset(DATASET_ID, written, env, dataset_dir="data/minari")
    env.close()
    assert len(load_dataset(f"minari:{DATASET_ID}", dataset_dir="data/minari")) == sum(LENGTHS)


def test_missing_dataset_lists_local_ones_and_never_downloads(minari_root: Path) -> None:
    start = time.perf_counter()
    with pytest.raises(DatasetError) as err:
        load_dataset("minari:D4RL/door/human-v2", dataset_dir=minari_root)
    assert time.perf_counter() - start < 5.0  # a remote attempt takes ~45 s to fail offline
    msg = str(err.value)
    assert "not available locally" in msg and DATASET_ID in msg and "never downloads" in msg
    with pytest.raises(DatasetError, match="local datasets: none"):
        mn.load_minari(DATASET_ID, dataset_dir=minari_root / "empty")


def test_missing_obs_key_lists_the_file_keys(minari_root: Path, tmp_path: Path) -> None:
    path = _copy_dataset(minari_root, tmp_path)
    with h5py.File(path, "a") as f:
        f.move("episode_1/observations/desired_goal", "episode_1/observations/goal")
    with pytest.raises(DatasetError) as err:
        mn.load_minari(DATASET_ID, dataset_dir=tmp_path)
    msg = str(err.value)
    assert "episode 1" in msg and "desired_goal" in msg and "goal" in msg


def test_shape_mismatch_with_the_space(minari_root: Path, tmp_path: Path) -> None:
    path = _copy_dataset(minari_root, tmp_path)
    with h5py.File(path, "a") as f:
        value = f["episode_2/observations/observation"][()]
        del f["episode_2/observations/observation"]
        f.create_dataset("episode_2/observations/observation", data=value[:, :3])
    with pytest.raises(
        DatasetError,
        match=r"episode 2: observations/observation: array of shape \(10, 3\), "
        r"expected \(10, 4\)",
    ):
        mn.load_minari(DATASET_ID, dataset_dir=tmp_path)


def test_flags_before_the_last_step(minari_root: Path, tmp_path: Path) -> None:
    path = _copy_dataset(minari_root, tmp_path)
    with h5py.File(path, "a") as f:
        f["episode_0/terminations"][3] = True
    with pytest.raises(DatasetError, match="episode 0: 'terminations' is set at step 3 before the last step 11"):
        mn.load_minari(DATASET_ID, dataset_dir=tmp_path)


def test_recorded_env_mismatch(written: list[EpisodeBuffer], tmp_path: Path) -> None:
    from gymnasium import spaces

    env = _pointmaze()
    # a dataset that claims the PointMaze env but stores 3-d actions: its spaces disagree with the env's
    bad = [
        EpisodeBuffer(
            id=b.id,
            observations=b.observations,
            actions=np.concatenate([b.actions, b.actions[:, :1]], 1),
            rewards=b.rewards,
            terminations=b.terminations,
            truncations=b.truncations,
            infos={},
        )
        for b in written
    ]
    mn.write_minari_dataset(
        "test/pointmaze/bad-v0", bad, env, dataset_dir=tmp_path, action_space=spaces.Box(-1.0, 1.0, (3,), np.float32)
    )
    env.close()
    with pytest.raises(DatasetError, match=r"action dim 3 does not match the env action space \(2,\)"):
        mn.load_minari("test/pointmaze/bad-v0", dataset_dir=tmp_path)
    ds = mn.load_minari("test/pointmaze/bad-v0", dataset_dir=tmp_path, check_env=False)
    assert ds.action_dim == 3 and ds.info["env_checked"] is False


def test_dataset_without_env(written: list[EpisodeBuffer], tmp_path: Path) -> None:
    from gymnasium import spaces

    obs_space = spaces.Dict(
        {
            k: spaces.Box(-np.inf, np.inf, written[0].observations[k].shape[1:], np.float64)
            for k in ("observation", "desired_goal", "achieved_goal")
        }
    )
    mn.write_minari_dataset(
        "test/noenv/data-v1",
        written,
        None,
        dataset_dir=tmp_path,
        observation_space=obs_space,
        action_space=spaces.Box(-1.0, 1.0, (2,), np.float32),
    )
    ds = mn.load_minari("test/noenv/data", dataset_dir=tmp_path)
    assert ds.info["env_checked"] is False and ds.obs_dim == 8
    with pytest.raises(ValueError, match="records no env spec"):
        make_minari_env("test/noenv/data-v1", dataset_dir=tmp_path)


def test_flattened_env_matches_the_data(minari_root: Path) -> None:
    ds = mn.load_minari(DATASET_ID, dataset_dir=minari_root)
    env = make_minari_env(DATASET_ID, dataset_dir=minari_root)
    assert env.observation_space.shape == (ds.obs_dim,) and env.observation_space.dtype == np.float32
    obs, _ = env.reset(seed=1)  # episode 1 was collected from reset(seed=0 + 1)
    np.testing.assert_allclose(obs, ds.observations[LENGTHS[0]], atol=1e-6)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert "is_success" in info
    env.close()


@pytest.mark.parametrize("name", ["fql_cfp", "qcfql_cfp", "fql"])
def test_algorithms_run_all_phases(minari_root: Path, name: str) -> None:
    import sb3_cfp

    ds = load_dataset(f"minari:{DATASET_ID}", dataset_dir=minari_root)
    env = make_minari_env(DATASET_ID, dataset_dir=minari_root)
    cfp = name.endswith("_cfp")
    model = sb3_cfp.ALGORITHMS[name](
        "MlpPolicy",
        env,
        dataset=ds,
        offline_steps=8,
        batch_size=16,
        policy_kwargs=dict(net_arch=[16, 16]),
        learning_starts=0,
        seed=0,
        **({"warmup_steps": 5} if cfp else {}),
    )
    model.learn(20)
    assert model.offline_updates == 8 and model.warmup_updates == (5 if cfp else 0)
    assert model.phase == "online" and model.num_timesteps == 20
    assert model.replay_buffer.offline_size == len(ds)
    env.close()
