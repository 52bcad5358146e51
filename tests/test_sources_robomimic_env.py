"""Robomimic low-dim envs on robosuite (no robomimic package): construction, spaces, reward, termination, ids."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from sb3_cfp.sources.robomimic import env as rme

IDS = [f"{task}-{kind}-low_dim" for task in ("lift", "can", "square") for kind in ("mh", "ph")]


def test_ids_registered_with_string_entry_points_and_reference_limits() -> None:
    rme.register_envs()  # idempotent
    rme.register_envs()
    for env_id in IDS:
        spec = gym.spec(env_id)
        assert spec.entry_point == "sb3_cfp.sources.robomimic.env:RobomimicLowDimEnv"
        assert spec.max_episode_steps == {"lift": 300, "can": 300, "square": 400}[env_id.split("-")[0]]
        assert spec.kwargs == {"task": env_id.split("-")[0]}


def test_importing_the_package_does_not_import_robosuite() -> None:
    code = "import sys, sb3_cfp, gymnasium; gymnasium.spec('lift-mh-low_dim'); assert 'robosuite' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[1])


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="needs a task"):
        rme.RobomimicLowDimEnv()
    with pytest.raises(ValueError, match="unknown robomimic task 'stack'"):
        rme.RobomimicLowDimEnv("stack")
    with pytest.raises(ValueError, match="unsupported render_mode 'human'"):
        rme.RobomimicLowDimEnv("lift", render_mode="human")


needs_robosuite = pytest.mark.skipif(importlib.util.find_spec("robosuite") is None, reason="robosuite not installed")


@pytest.fixture(scope="module")
def lift_env() -> Iterator[gym.Env]:
    pytest.importorskip("robosuite")
    env = gym.make("lift-mh-low_dim")
    yield env
    env.close()


@needs_robosuite
def test_lift_spaces_reset_and_step(lift_env: gym.Env) -> None:
    assert lift_env.observation_space.shape == (19,) and lift_env.observation_space.dtype == np.float32
    assert lift_env.action_space == gym.spaces.Box(-1.0, 1.0, (7,), np.float32)
    obs, info = lift_env.reset(seed=1)
    again, _ = lift_env.reset(seed=1)
    other, _ = lift_env.reset(seed=2)
    np.testing.assert_array_equal(obs, again)
    assert not np.allclose(obs[9:], other[9:])  # a different cube placement
    assert obs.dtype == np.float32 and lift_env.observation_space.contains(obs)
    assert info == {"success": False, "is_success": False}
    raw = lift_env.unwrapped.robosuite_env._get_observations(force_update=True)
    flat = np.concatenate(
        [raw["robot0_eef_pos"], raw["robot0_eef_quat"], raw["robot0_gripper_qpos"], raw["object-state"]]
    )
    np.testing.assert_allclose(other, flat.astype(np.float32), atol=1e-6)  # the state after the last reset
    obs, reward, terminated, truncated, info = lift_env.step(np.zeros(7, dtype=np.float32))
    assert reward == -1.0 and not terminated and not truncated and info["is_success"] is False
    with pytest.raises(ValueError, match=r"expected an action of shape \(7,\)"):
        lift_env.step(np.zeros(6))


@needs_robosuite
def test_success_terminates_with_reward_zero(lift_env: gym.Env) -> None:
    from sb3_cfp.sources.robomimic.generate import LiftPolicy

    obs, _ = lift_env.reset(seed=0)
    rs_env = lift_env.unwrapped.robosuite_env
    policy = LiftPolicy(rs_env)
    rewards = []
    for _ in range(150):
        action = policy.act(rs_env._get_observations(force_update=True))
        obs, reward, terminated, truncated, info = lift_env.step(action)
        rewards.append(reward)
        if terminated or truncated:
            break
    assert terminated and not truncated
    assert reward == 0.0 and info["success"] and info["is_success"]
    assert set(rewards[:-1]) == {-1.0}


@needs_robosuite
def test_time_limits() -> None:
    env = gym.make("lift-mh-low_dim", max_episode_steps=3)  # e.g. 500 for the CFP paper's episode length
    env.reset(seed=0)
    flags = [env.step(np.zeros(7))[3] for _ in range(3)]
    assert flags == [False, False, True]
    env.close()
    inner = rme.RobomimicLowDimEnv("lift", max_episode_steps=2)
    inner.reset(seed=0)
    assert [inner.step(np.zeros(7))[3] for _ in range(2)] == [False, True]
    inner.close()


@needs_robosuite
def test_can_from_task_and_legacy_env_args(tmp_path: Path) -> None:
    env = rme.RobomimicLowDimEnv("can")
    assert env.observation_space.shape == (23,) and env.robosuite_env.__class__.__name__ == "PickPlaceCan"
    env.close()
    legacy = {  # robosuite <= 1.4 / robomimic v141 files: a part-controller config
        "env_name": "PickPlaceCan",
        "type": 1,
        "env_version": "1.4.1",
        "env_kwargs": {
            "robots": ["Panda"],
            "controller_configs": {  # as in robomimic v141 low_dim files
                "type": "OSC_POSE",
                "input_max": 1,
                "input_min": -1,
                "output_max": [0.05, 0.05, 0.05, 0.5, 0.5, 0.5],
                "output_min": [-0.05, -0.05, -0.05, -0.5, -0.5, -0.5],
                "kp": 150,
                "damping_ratio": 1,
                "impedance_mode": "fixed",
                "kp_limits": [0, 300],
                "damping_ratio_limits": [0, 10],
                "position_limits": None,
                "orientation_limits": None,
                "uncouple_pos_ori": True,
                "control_delta": True,
                "interpolation": None,
                "ramp_ratio": 0.2,
            },
            "control_freq": 20,
            "has_renderer": True,
            "ignore_done": False,
            "horizon": 10,
            "reward_shaping": True,
        },
    }
    import h5py

    path = tmp_path / "legacy.hdf5"
    with h5py.File(path, "w") as f:
        f.create_group("data").attrs["env_args"] = json.dumps(legacy)
    env = gym.make("can-ph-low_dim", dataset_path=str(path))
    assert env.observation_space.shape == (23,)
    assert env.unwrapped.robosuite_env.ignore_done  # robosuite's own horizon is off: the wrapper decides
    env.reset(seed=0)
    for _ in range(12):
        _, reward, terminated, _, _ = env.step(np.zeros(7))
        assert reward == -1.0 and not terminated
    env.close()
    with pytest.raises(ValueError, match="task 'lift' does not match"):
        rme.RobomimicLowDimEnv("lift", dataset_path=path)


@needs_robosuite
def test_env_args_errors(tmp_path: Path) -> None:
    import h5py

    path = tmp_path / "no_env_args.hdf5"
    with h5py.File(path, "w") as f:
        f.create_group("data")
    with pytest.raises(ValueError, match="no 'env_args' attribute"):
        rme.RobomimicLowDimEnv(dataset_path=path)
    with pytest.raises(ValueError, match="only robosuite envs"):
        rme.parse_env_meta({"env_name": "x", "env_kwargs": {}, "type": 2})
    with pytest.raises(ValueError, match="lacks"):
        rme.parse_env_meta('{"env_name": "Lift"}')
    with pytest.raises(FileNotFoundError):
        rme.read_env_meta(tmp_path / "missing.hdf5")


@needs_robosuite
def test_rgb_rendering_is_lazy() -> None:
    env = rme.RobomimicLowDimEnv("lift", render_mode="rgb_array", render_size=(32, 48))
    assert env._renderer is None
    env.reset(seed=0)
    try:
        frame = env.render()
    except Exception as exc:  # no GL backend on this machine
        env.close()
        pytest.skip(f"offscreen rendering unavailable: {exc!r}")
    assert frame.shape == (32, 48, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()


@needs_robosuite
def test_works_with_sb3_env_checker_and_vec_env() -> None:
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.env_util import make_vec_env

    env = rme.RobomimicLowDimEnv("lift")
    check_env(env, warn=False)
    env.close()
    venv = make_vec_env("lift-mh-low_dim", n_envs=1, seed=0)
    venv.reset()
    _, rewards, dones, infos = venv.step(np.zeros((1, 7), dtype=np.float32))
    assert rewards.tolist() == [-1.0] and dones.tolist() == [False] and infos[0]["is_success"] is False
    venv.close()


@needs_robosuite
@pytest.mark.parametrize("task", ["lift", "can", "square"])
def test_env_creation_warns_nothing(task: str) -> None:
    """Making, vectorising, resetting and stepping each task's env under warnings-as-errors."""
    import warnings

    from stable_baselines3.common.vec_env import DummyVecEnv

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        venv = DummyVecEnv([lambda: gym.make(rme.env_id(task, "mh"))])
        venv.reset()
        venv.step(np.zeros((1, *venv.action_space.shape), dtype=np.float32))
        venv.close()
