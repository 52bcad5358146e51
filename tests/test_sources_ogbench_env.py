"""OGBench singletask env factory, wrappers and gymnasium registration."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium
import mujoco
import numpy as np
import pytest

pytest.importorskip("ogbench")

from sb3_cfp.datasets.core import check_spaces  # noqa: E402
from sb3_cfp.sources.ogbench import env as ogb_envs  # noqa: E402
from sb3_cfp.sources.ogbench import facts  # noqa: E402
from sb3_cfp.sources.ogbench.load import load_ogbench  # noqa: E402
from sb3_cfp.sources.wrappers import IsSuccessWrapper, SparseRewardWrapper, sparse_reward  # noqa: E402

TASK2 = "cube-double-play-singletask-task2-v0"
ZERO_ACTION = np.zeros(5, dtype=np.float32)


def _wrappers(env: gymnasium.Env) -> list[gymnasium.Env]:
    chain = []
    while isinstance(env, gymnasium.Wrapper):
        chain.append(env)
        env = env.env
    return chain


def _time_limits(env: gymnasium.Env) -> list[int]:
    return [w._max_episode_steps for w in _wrappers(env) if isinstance(w, gymnasium.wrappers.TimeLimit)]


def spec_id(domain: str) -> str:
    return f"{domain}-singletask-task1-v0"  # ogbench's own registration


def _teleport_cubes_to_goal(env: gymnasium.Env) -> None:
    """Put every cube on its task target (singletask envs do not permute the cubes)."""
    unwrapped = env.unwrapped
    for i, goal in enumerate(unwrapped.cur_task_info["goal_xyzs"]):
        unwrapped._data.joint(f"object_joint_{i}").qpos[:3] = goal
        unwrapped._data.joint(f"object_joint_{i}").qpos[3:] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(unwrapped._model, unwrapped._data)


def test_spaces_match_dataset_and_is_success(ogbench_data_dir: Path) -> None:
    env = ogb_envs.make_ogbench_env(TASK2)
    dataset = load_ogbench(TASK2, dataset_dir=ogbench_data_dir)
    check_spaces(dataset, env.observation_space, env.action_space)
    assert _time_limits(env) == [500]
    assert env.unwrapped._success_timing == "post"  # the default (ogbench 1.1.x behaviour, see docs/ogbench.md)
    assert not any(isinstance(w, SparseRewardWrapper) for w in _wrappers(env))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (37,)
    _, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert info["is_success"] is False and info["success"] is False
    assert reward == -2.0 and not terminated and not truncated
    env.close()


@pytest.mark.parametrize("domain", list(facts.DOMAINS))
def test_domain_tables_match_envs(domain: str) -> None:
    spec = data_spec = facts.DOMAINS[domain]
    env = ogb_envs.make_ogbench_env(f"{domain}-play-singletask-task1-v0", sparse=False)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (spec.obs_dim,) and env.action_space.shape == (5,)
    model = env.unwrapped._model
    assert (model.nq, model.nv) == (data_spec.qpos_dim, data_spec.qvel_dim)
    assert getattr(env.unwrapped, "_num_buttons", 0) == data_spec.num_buttons
    assert _time_limits(env) == [spec.time_limit] == [gymnasium.spec(spec_id(domain)).max_episode_steps]
    env.close()
    default = ogb_envs.make_ogbench_env(f"{domain}-play-singletask-v0", sparse=False)
    assert default.unwrapped._reward_task_id == spec.default_task  # ogbench maps task 0 to its default
    default.close()


@pytest.mark.parametrize("timing", ["post", "pre"])
def test_success_timing(timing: str) -> None:
    env = ogb_envs.make_ogbench_env(TASK2, success_timing=timing)
    env.reset(seed=0)
    _teleport_cubes_to_goal(env)
    _, reward, terminated, _, info = env.step(ZERO_ACTION)
    if timing == "post":
        # r, terminated and success of s_{t+1}: the episode ends on the step that reaches the goal.
        assert (reward, terminated, info["success"], info["is_success"]) == (0.0, True, True, True)
    else:
        # Of s_t: the flags lag by one step.
        assert (terminated, info["success"]) == (False, False)
        _, reward, terminated, _, info = env.step(ZERO_ACTION)
        assert (reward, terminated, info["is_success"]) == (0.0, True, True)
    env.close()
    with pytest.raises(ValueError, match="success_timing"):
        ogb_envs.make_ogbench_env(TASK2, success_timing="during")


def test_sparse_env_rewards() -> None:
    env = ogb_envs.make_ogbench_env("cube-double-play-sparse-singletask-task2-v0")
    env.reset(seed=1)
    rewards = set()
    for _ in range(5):
        _, reward, _, _, info = env.step(env.action_space.sample())
        rewards.add(reward)
        assert info["dense_reward"] in (-2.0, -1.0)
    _teleport_cubes_to_goal(env)
    _, reward, terminated, _, info = env.step(ZERO_ACTION)
    rewards.add(reward)
    assert rewards == {-1.0, 0.0} and terminated and info["dense_reward"] == 0.0
    env.close()
    assert any(
        isinstance(w, SparseRewardWrapper)
        for w in _wrappers(ogb_envs.make_ogbench_env("scene-play-singletask-task2-v0"))
    )
    dense_scene = ogb_envs.make_ogbench_env("scene-play-singletask-task2-v0", sparse=False)
    assert not any(isinstance(w, SparseRewardWrapper) for w in _wrappers(dense_scene))
    assert sparse_reward(-3.0) == -1.0 and sparse_reward(0.0) == 0.0
    with pytest.raises(ValueError, match="<= 0"):
        sparse_reward(1.0)


def test_max_episode_steps_override() -> None:
    env = ogb_envs.make_ogbench_env(TASK2, max_episode_steps=3)
    assert _time_limits(env) == [3]
    env.reset(seed=0)
    truncated = [env.step(env.action_space.sample())[3] for _ in range(3)]
    assert truncated == [False, False, True]


def test_unknown_env_id() -> None:
    for bad in ("cube-fivefold-play-singletask-task2-v0", "cube-double-play-singletask-task6-v0", "cube-double-v0"):
        with pytest.raises(ValueError, match="valid domains: cube-double, cube-triple, cube-quadruple") as info:
            ogb_envs.make_ogbench_env(bad)
        assert repr(bad) in str(info.value) and "task1, task2" in str(info.value)


def test_is_success_wrapper_requires_success_key() -> None:
    class NoSuccess(gymnasium.Env):
        observation_space = gymnasium.spaces.Box(-1, 1, (1,))
        action_space = gymnasium.spaces.Box(-1, 1, (1,))

        def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
            return np.zeros(1, np.float32), {}

        def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
            return np.zeros(1, np.float32), 0.0, False, False, {}

    env = IsSuccessWrapper(NoSuccess())
    env.reset()
    with pytest.raises(KeyError, match="'success'"):
        env.step(np.zeros(1))


def test_registration() -> None:
    ids = facts.ogbench_env_ids()
    assert len(facts.ogbench_env_ids(include_default_task=False, include_sparse=False)) == 25
    assert len(ids) == 60 and "scene-play-sparse-singletask-task5-v0" in ids and "puzzle-4x4-play-singletask-v0" in ids
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # re-registering would warn "Overriding environment"
        ogb_envs.register_envs()
        ogb_envs.register_envs()
    assert all(i in gymnasium.registry for i in ids)
    assert gymnasium.spec("cube-triple-play-singletask-task3-v0").max_episode_steps == 1000

    env = gymnasium.make(TASK2)
    assert env.spec.max_episode_steps == 500 and _time_limits(env) == [500]  # gymnasium's TimeLimit only
    assert env.unwrapped._success_timing == "post"
    env.reset(seed=0)
    _, _, _, _, info = env.step(env.action_space.sample())
    assert info["is_success"] is False
    env.close()
    short = gymnasium.make("scene-play-sparse-singletask-task1-v0", max_episode_steps=2, success_timing="pre")
    assert _time_limits(short) == [2] and short.unwrapped._success_timing == "pre"
    short.reset(seed=0)
    steps = [short.step(short.action_space.sample()) for _ in range(2)]
    assert [s[1] for s in steps] == [-1.0, -1.0] and steps[-1][3] is True


def test_registration_imports_no_simulator() -> None:
    code = (
        "import sys; from sb3_cfp.sources.ogbench.env import register_envs; register_envs(); "
        "import gymnasium; assert 'cube-double-play-singletask-task2-v0' in gymnasium.registry; "
        "bad = [m for m in ('ogbench', 'mujoco', 'dm_control') if m in sys.modules]; assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[1])


@pytest.mark.parametrize("domain", sorted(facts.DOMAINS))
def test_env_creation_warns_nothing(domain: str) -> None:
    """Making, vectorising, resetting and stepping each domain's env under warnings-as-errors."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        venv = DummyVecEnv([lambda: gymnasium.make(facts.task_id(domain, 1), render_mode="rgb_array")])
        venv.reset()
        venv.step(np.zeros((1, 5), dtype=np.float32))
        venv.close()


def test_action_space_is_ogbenchs() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        theirs = gymnasium.make(spec_id("cube-double")).unwrapped.action_space
    assert caught, "ogbench builds its action space from float64 bounds without a warning now: drop the override"
    assert theirs == ogb_envs.ACTION_SPACE
    ours = gymnasium.make(TASK2).unwrapped
    assert ours.action_space == theirs and type(ours).__name__ == "CubeEnv"
    assert ours.action_space is not ours.action_space, "a new space at each access, as ogbench's"
