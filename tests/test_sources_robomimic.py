"""Robomimic hdf5 loader (hand-written files in the exact layout), scripted demo generator, and algorithms on them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

h5py = pytest.importorskip("h5py")

from sb3_cfp.datasets import DatasetError, check_spaces, load_dataset  # noqa: E402
from sb3_cfp.sources.robomimic import facts  # noqa: E402
from sb3_cfp.sources.robomimic import load as rm  # noqa: E402

OBS_SHAPES = {"robot0_eef_pos": (3,), "robot0_eef_quat": (4,), "robot0_gripper_qpos": (2,), "object": (10,)}
EXTRA_KEYS = {"robot0_joint_pos": (7,)}  # stored, but not part of the flat observation
DEMO_LENGTHS = {"demo_10": 3, "demo_2": 5, "demo_1": 4}  # written out of order: loading must sort by integer


def _make_arrays(seed: int = 0) -> dict[str, dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    demos = {}
    for name, length in DEMO_LENGTHS.items():
        obs = {k: rng.normal(size=(length, *s)) for k, s in {**OBS_SHAPES, **EXTRA_KEYS}.items()}
        next_obs = {k: rng.normal(size=(length, *s)) for k, s in {**OBS_SHAPES, **EXTRA_KEYS}.items()}
        actions = rng.uniform(-1.0, 1.0, size=(length, 7))
        actions[0, 0] = 1.0  # on the bound: clipped to 1 - 1e-5 by the loader
        rewards = np.zeros(length)
        dones = np.zeros(length)
        rewards[-2:] = 1.0  # success at the last two states (done_mode 2: dones = success or last step)
        dones[-2:] = 1.0
        demos[name] = {"obs": obs, "next_obs": next_obs, "actions": actions, "rewards": rewards, "dones": dones}
    return demos


def _write(path: Path, demos: dict[str, dict], env_args: dict | None = None, masks: dict | None = None) -> Path:
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        for name, d in demos.items():
            g = data.create_group(name)
            g.attrs["num_samples"] = len(d["actions"])
            g.attrs["model_file"] = "<mujoco/>"
            for field in ("actions", "rewards", "dones"):
                g.create_dataset(field, data=d[field])
            g.create_dataset("states", data=np.zeros((len(d["actions"]), 4)))
            for group in ("obs", "next_obs"):
                sub = g.create_group(group)
                for key, value in d[group].items():
                    sub.create_dataset(key, data=value)
        data.attrs["total"] = sum(len(d["actions"]) for d in demos.values())
        data.attrs["env_args"] = json.dumps(env_args or {"env_name": "Lift", "type": 1, "env_kwargs": {}})
        if masks is not None:
            m = f.create_group("mask")
            for key, names in masks.items():
                m.create_dataset(key, data=np.array(names, dtype="S"))
    return path


@pytest.fixture()
def demos() -> dict[str, dict]:
    return _make_arrays()


@pytest.fixture()
def hdf5_file(tmp_path: Path, demos: dict[str, dict]) -> Path:
    return _write(tmp_path / "tiny.hdf5", demos, masks={"train": ["demo_1", "demo_10"], "valid": ["demo_2"]})


def _expected(demos: dict[str, dict], names: list[str]) -> dict[str, np.ndarray]:
    def cat(group: str) -> np.ndarray:
        return np.concatenate([np.concatenate([demos[n][group][k] for k in OBS_SHAPES], axis=1) for n in names])

    dones = np.concatenate([demos[n]["dones"] for n in names])
    return {
        "observations": cat("obs"),
        "next_observations": cat("next_obs"),
        "actions": np.clip(np.concatenate([demos[n]["actions"] for n in names]), -1 + 1e-5, 1 - 1e-5),
        "rewards": np.concatenate([demos[n]["rewards"] for n in names]) - 1.0,
        "terminals": dones,
        "masks": 1.0 - dones,
    }


# ----------------------------------------------------------------------------------------------- round trip
def test_round_trip_equals_written_arrays(hdf5_file: Path, demos: dict[str, dict]) -> None:
    ds = rm.load_robomimic(str(hdf5_file))
    order = ["demo_1", "demo_2", "demo_10"]
    assert ds.info["demos"] == order
    assert ds.info["demo_lengths"] == [DEMO_LENGTHS[n] for n in order]
    assert ds.obs_dim == 19 and ds.action_dim == 7 and len(ds) == sum(DEMO_LENGTHS.values())
    for field, value in _expected(demos, order).items():
        np.testing.assert_allclose(getattr(ds, field), value, rtol=0, atol=1e-6, err_msg=field)
        assert getattr(ds, field).dtype == np.float32
    assert ds.actions.max() == np.float32(1 - 1e-5)
    assert ds.info["source"] == "robomimic" and ds.info["env_args"]["env_name"] == "Lift"


def test_options_obs_keys_reward_shift_and_no_clip(hdf5_file: Path, demos: dict[str, dict]) -> None:
    ds = rm.load_robomimic(
        str(hdf5_file), obs_keys=("object", "robot0_joint_pos"), reward_shift=0.0, action_clip_eps=None
    )
    names = ["demo_1", "demo_2", "demo_10"]
    obs = np.concatenate(
        [np.concatenate([demos[n]["obs"]["object"], demos[n]["obs"]["robot0_joint_pos"]], 1) for n in names]
    )
    np.testing.assert_allclose(ds.observations, obs, atol=1e-6)
    np.testing.assert_array_equal(ds.rewards, np.concatenate([demos[n]["rewards"] for n in names]))
    assert ds.actions.max() == 1.0


def test_last_step_of_each_demo_is_an_episode_end_even_without_done(tmp_path: Path, demos: dict[str, dict]) -> None:
    for d in demos.values():  # done_mode 0 (done only at success): no done on a failed demo's last step
        d["dones"][:] = 0.0
    ds = rm.load_robomimic(str(_write(tmp_path / "d0.hdf5", demos)))
    ends = np.cumsum([DEMO_LENGTHS[n] for n in ("demo_1", "demo_2", "demo_10")]) - 1
    expected = np.zeros(len(ds))
    expected[ends] = 1.0
    np.testing.assert_array_equal(ds.terminals, expected)
    np.testing.assert_array_equal(ds.masks, np.ones(len(ds)))  # truncation bootstraps


def test_filter_key(hdf5_file: Path, demos: dict[str, dict]) -> None:
    ds = rm.load_robomimic(str(hdf5_file), filter_key="train")
    assert ds.info["demos"] == ["demo_1", "demo_10"]
    np.testing.assert_allclose(ds.observations, _expected(demos, ["demo_1", "demo_10"])["observations"], atol=1e-6)
    with pytest.raises(DatasetError, match=r"no filter key 'mask/better'.*\['train', 'valid'\]"):
        rm.load_robomimic(str(hdf5_file), filter_key="better")


def test_name_maps_to_root_directory(tmp_path: Path, demos: dict[str, dict], monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "lift" / "mh" / "low_dim_v15.hdf5"
    target.parent.mkdir(parents=True)
    _write(target, demos)
    assert len(load_dataset("lift-mh-low_dim", dataset_dir=tmp_path)) == len(rm.load_robomimic(str(target)))
    monkeypatch.setenv(facts.DATA_DIR.env_var, str(tmp_path))
    ds = load_dataset("lift-mh-low_dim")
    assert ds.name == "lift-mh-low_dim" and ds.info["path"] == str(target)
    assert facts.robomimic_path("can-mg-low_dim", "/r") == Path("/r/can/mg/low_dim_sparse_v15.hdf5")


def test_missing_file_says_where_and_how(tmp_path: Path) -> None:
    with pytest.raises(DatasetError) as err:
        load_dataset("square-mh-low_dim", dataset_dir=tmp_path)
    msg = str(err.value)
    assert str(tmp_path / "square" / "mh" / "low_dim_v15.hdf5") in msg
    assert "amandlek/robomimic" in msg and "sb3_cfp.sources.robomimic" in msg
    with pytest.raises(DatasetError, match="does not exist") as err:
        load_dataset(str(tmp_path / "nope.hdf5"))
    assert "is relative" not in str(err.value)


def test_a_missing_relative_path_names_the_working_directory(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    for kwargs in ({"dataset_dir": "data"}, {}):
        name = "lift-mh-low_dim" if kwargs else "data/robomimic_scripted/lift.hdf5"
        with pytest.raises((DatasetError, FileNotFoundError)) as err:
            load_dataset(name, **kwargs)
        assert f"is relative: it was looked for under the working directory {tmp_path}" in str(err.value)
    with pytest.raises(DatasetError, match="not a robomimic dataset name"):
        rm.load_robomimic("lift-mh")


# ----------------------------------------------------------------------------------------------- bad files
def test_missing_data_group(tmp_path: Path) -> None:
    path = tmp_path / "bad.hdf5"
    with h5py.File(path, "w") as f:
        f.create_group("something")
    with pytest.raises(DatasetError, match=r"no 'data' group.*\['something'\]"):
        rm.load_robomimic(str(path))


def test_no_demos(tmp_path: Path) -> None:
    path = tmp_path / "bad.hdf5"
    with h5py.File(path, "w") as f:
        f.create_group("data")
    with pytest.raises(DatasetError, match="no 'demo_N' groups"):
        rm.load_robomimic(str(path))


def test_demo_without_actions(tmp_path: Path, demos: dict[str, dict]) -> None:
    path = _write(tmp_path / "bad.hdf5", demos)
    with h5py.File(path, "a") as f:
        del f["data/demo_2/actions"]
    with pytest.raises(DatasetError, match=r"data/demo_2: missing dataset 'actions'"):
        rm.load_robomimic(str(path))


def test_missing_obs_key_lists_available_keys(tmp_path: Path, demos: dict[str, dict]) -> None:
    path = _write(tmp_path / "bad.hdf5", demos)
    with h5py.File(path, "a") as f:
        f.move("data/demo_1/next_obs/object", "data/demo_1/next_obs/object-state")
    with pytest.raises(DatasetError) as err:
        rm.load_robomimic(str(path))
    msg = str(err.value)
    assert "data/demo_1" in msg and "'next_obs/object'" in msg and "object-state" in msg and "robot0_eef_pos" in msg
    with pytest.raises(DatasetError, match="missing observation key 'obs/cube_pos'"):
        rm.load_robomimic(str(_write(tmp_path / "ok.hdf5", demos)), obs_keys=("cube_pos",))


@pytest.mark.parametrize(
    ("field", "shape", "pattern"),
    [
        ("rewards", (4,), r"'rewards' has shape \(4,\), expected \(5,\)"),
        ("dones", (6,), r"'dones' has shape \(6,\), expected \(5,\)"),
        ("obs/object", (4, 10), r"'obs/object' has shape \(4, 10\), expected 5 rows"),
    ],
)
def test_inconsistent_lengths(tmp_path: Path, demos: dict[str, dict], field: str, shape: tuple, pattern: str) -> None:
    path = _write(tmp_path / "bad.hdf5", demos)
    with h5py.File(path, "a") as f:
        del f[f"data/demo_2/{field}"]
        f.create_dataset(f"data/demo_2/{field}", data=np.zeros(shape))
    with pytest.raises(DatasetError, match=pattern):
        rm.load_robomimic(str(path))


def test_num_samples_and_dims_must_agree(tmp_path: Path, demos: dict[str, dict]) -> None:
    path = _write(tmp_path / "bad.hdf5", demos)
    with h5py.File(path, "a") as f:
        f["data/demo_1"].attrs["num_samples"] = 99
    with pytest.raises(DatasetError, match="num_samples=99 but 'actions' has 4 rows"):
        rm.load_robomimic(str(path))
    demos["demo_10"]["actions"] = np.zeros((3, 6))
    with pytest.raises(DatasetError, match="action dim 6 differs"):
        rm.load_robomimic(str(_write(tmp_path / "bad2.hdf5", demos)))


def test_actions_out_of_range_and_bad_dones(tmp_path: Path, demos: dict[str, dict]) -> None:
    demos["demo_1"]["actions"][1, 3] = 1.5
    with pytest.raises(DatasetError, match=r"actions lie outside \[-1, 1\]"):
        rm.load_robomimic(str(_write(tmp_path / "bad.hdf5", demos)))
    demos["demo_1"]["actions"][1, 3] = 0.0
    demos["demo_1"]["dones"][0] = 0.5
    with pytest.raises(DatasetError, match="'dones' must hold only 0/1"):
        rm.load_robomimic(str(_write(tmp_path / "bad2.hdf5", demos)))


def test_shape_mismatch_with_env_spaces(hdf5_file: Path) -> None:
    from gymnasium import spaces

    ds = rm.load_robomimic(str(hdf5_file))
    box = spaces.Box(-1.0, 1.0, (7,))
    check_spaces(ds, spaces.Box(-np.inf, np.inf, (19,)), box)
    with pytest.raises(DatasetError, match=r"observation dim 19 does not match the env observation space \(23,\)"):
        check_spaces(ds, spaces.Box(-np.inf, np.inf, (23,)), box)


def test_scripted_file_refused_under_official_name(tmp_path: Path, demos: dict[str, dict]) -> None:
    target = tmp_path / "lift" / "mh" / "low_dim_v15.hdf5"
    target.parent.mkdir(parents=True)
    _write(target, demos)
    with h5py.File(target, "a") as f:
        f["data"].attrs["sb3_cfp_source"] = "scripted"
    with pytest.raises(DatasetError, match="holds scripted demos"):
        load_dataset("lift-mh-low_dim", dataset_dir=tmp_path)
    ds = load_dataset(str(target))  # by path it loads, labelled as scripted
    assert ds.info["source"] == "scripted" and ds.name.endswith("(scripted)")


# ----------------------------------------------------------------------------------------------- scripted demos
from sb3_cfp.sources.robomimic import generate as scripted  # noqa: E402

SEED = 3


@pytest.fixture(scope="module")
def scripted_lift(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two scripted Lift demos (about 110 transitions), written through the command-line entry point."""
    pytest.importorskip("robosuite")
    out = tmp_path_factory.mktemp("scripted") / "lift_scripted.hdf5"
    assert scripted.main(["--task", "lift", "--episodes", "2", "--out", str(out), "--seed", str(SEED)]) == 0
    return out


def test_scripted_file_has_the_mh_layout(scripted_lift: Path) -> None:
    with h5py.File(scripted_lift, "r") as f:
        data = f["data"]
        assert data.attrs["sb3_cfp_source"] == "scripted"
        env_args = json.loads(data.attrs["env_args"])
        assert env_args["env_name"] == "Lift" and env_args["type"] == 1
        assert env_args["env_kwargs"]["controller_configs"]["type"] == "BASIC"
        names = sorted(data.keys())
        assert names == ["demo_0", "demo_1"]
        total = 0
        for name in names:
            g = data[name]
            t = int(g.attrs["num_samples"])
            total += t
            assert "<mujoco" in g.attrs["model_file"]
            assert g["actions"].shape == (t, 7) and g["rewards"].shape == (t,) and g["dones"].shape == (t,)
            assert g["states"].shape[0] == t
            for group in ("obs", "next_obs"):
                assert set(OBS_SHAPES) <= set(g[group].keys())
                assert "object-state" not in g[group]
                for key, shape in OBS_SHAPES.items():
                    assert g[group][key].shape == (t, *shape)
            # next_obs[t] is obs[t + 1]
            np.testing.assert_array_equal(g["next_obs/object"][:-1], g["obs/object"][1:])
            rewards, dones = g["rewards"][()], g["dones"][()]
            assert rewards[-1] == 1.0 and set(np.unique(rewards)) <= {0.0, 1.0}
            expected_dones = rewards.copy()
            expected_dones[-1] = 1.0
            np.testing.assert_array_equal(dones, expected_dones)  # done_mode 2
        assert int(data.attrs["total"]) == total
        assert [x.decode() for x in f["mask/train"][()]] == ["demo_0"]
        assert [x.decode() for x in f["mask/valid"][()]] == ["demo_1"]
        assert {"better", "okay"} <= set(f["mask"].keys())


def test_scripted_demos_load_and_match_the_env(scripted_lift: Path) -> None:
    from sb3_cfp.sources.robomimic.env import RobomimicLowDimEnv

    ds = load_dataset(str(scripted_lift))
    assert ds.info["source"] == "scripted" and ds.obs_dim == 19
    env = RobomimicLowDimEnv(dataset_path=scripted_lift)
    try:
        check_spaces(ds, env.observation_space, env.action_space)
        obs, _ = env.reset(seed=SEED)  # the generator seeds episode i with seed + i: same placement
        np.testing.assert_allclose(obs, ds.observations[0], atol=1e-6)
    finally:
        env.close()


def test_generator_refuses_mh_paths_and_unknown_tasks(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="refusing to write scripted demos"):
        scripted.generate_scripted_demos("lift", 1, tmp_path / "lift" / "mh" / "low_dim_v15.hdf5")
    with pytest.raises(ValueError, match="no scripted controller for task 'square'"):
        scripted.generate_scripted_demos("square", 1, tmp_path / "sq.hdf5")


# ----------------------------------------------------------------------------------------------- algorithms
ALGORITHM_NAMES = ["fql", "fql_cfp", "qc", "qc_cfp", "qcfql", "qcfql_cfp", "qcfql_nstep", "qcfql_nstep_cfp"]


@pytest.mark.parametrize("name", ALGORITHM_NAMES)
def test_algorithms_run_all_phases_on_scripted_lift(scripted_lift: Path, name: str) -> None:
    sb3_cfp = pytest.importorskip("sb3_cfp")
    cls = sb3_cfp.ALGORITHMS[name]
    cfp = name.endswith("_cfp")
    model = cls(
        "MlpPolicy",
        "lift-mh-low_dim",
        dataset=str(scripted_lift),
        offline_steps=6,
        batch_size=16,
        policy_kwargs=dict(net_arch=[16, 16]),
        learning_starts=0,
        seed=0,
        **({"warmup_steps": 4} if cfp else {}),
    )
    try:
        model.learn(12)
        assert model.offline_updates == 6
        assert model.warmup_updates == (4 if cfp else 0)
        assert model.phase == "online" and model.num_timesteps == 12
        assert model.replay_buffer.offline_size == len(load_dataset(str(scripted_lift)))
    finally:
        model.env.close()
