"""The evaluation protocol (sb3_cfp.common.evaluation): an episode depends on the policy and its seed only, and the
callback, the experiments' evaluator and the diagnostic's rollouts all run it."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from helpers import PointEnv, make_model
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

from sb3_cfp.common.callbacks import PhaseEvalCallback
from sb3_cfp.common.checkpoints import capture_rng_state
from sb3_cfp.common.evaluation import EvaluationRecord, evaluate_episodes, evaluation_envs, success_flag
from sb3_cfp.diagnostics.mismatch import as_vec_env, rollout
from sb3_cfp.experiments.evaluation import Evaluator

KEYS = ["fql", "qc", "qcfql", "qcfql_nstep"]
PER_EPISODE = ("successes", "returns", "lengths")


class UnevenPointEnv(PointEnv):
    """PointEnv whose time limit depends on the reset seed, so that side-by-side episodes end at different steps,
    and whose reward is the distance to the goal, so that a return tells the actions apart."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.starts: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None):  # type: ignore[override]
        self.max_steps = 4 + (seed or 0) % 9
        obs, info = super().reset(seed=seed, options=options)
        self.starts.append(obs)
        return obs, info

    def step(self, action):  # type: ignore[override]
        obs, _, terminated, truncated, info = super().step(action)
        return obs, -float(np.linalg.norm(self._pos - self._goal)), terminated, truncated, info


class BothFlagsEnv(PointEnv):
    """Reports ``success`` and ``is_success`` with different values: which one an evaluator reads shows."""

    def step(self, action):  # type: ignore[override]
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, reward, terminated, truncated, {"success": True, "is_success": False}


@pytest.fixture(scope="module", params=KEYS)
def trained(request: pytest.FixtureRequest):
    model = make_model(request.param, offline_steps=20)
    model.pretrain()
    return model


def run(model, episodes: int, seed: int = 7, n_envs: int = 1, **kwargs) -> EvaluationRecord:
    return evaluate_episodes(model.policy, [UnevenPointEnv() for _ in range(n_envs)], episodes, seed, **kwargs)


def per_episode(record: dict) -> dict:
    return {key: record[key] for key in PER_EPISODE}


def callback_on(model, env, **kwargs) -> PhaseEvalCallback:
    callback = PhaseEvalCallback(env, **kwargs)
    callback.init_callback(model)
    return callback


@pytest.mark.parametrize("n_envs", [3, 8])
def test_episodes_side_by_side_are_the_same_episodes(trained, n_envs: int) -> None:
    one = run(trained, 8)
    many = run(trained, 8, n_envs=n_envs)
    assert one.pop("wall_s") >= 0 and many.pop("wall_s") >= 0
    # a batched matmul rounds differently in the last bits; on this env that changes no step count or success
    assert one["lengths"] == many["lengths"] and one["successes"] == many["successes"]
    np.testing.assert_allclose(one["returns"], many["returns"], rtol=1e-6)
    assert len(set(one["lengths"])) > 1  # episodes ended at different steps: the slots really went out of step


def test_an_episode_depends_on_its_own_seed_only(trained) -> None:
    first = run(trained, 6, seed=10)
    shifted = run(trained, 4, seed=12)  # episodes 2..5 of the first call are episodes 0..3 here
    for key in PER_EPISODE:
        assert shifted[key] == first[key][2:]  # exactly: the same computations, whatever came before
    other = run(trained, 6, seed=11)
    assert other["returns"] != first["returns"]


def test_evaluation_leaves_the_training_random_streams_alone(trained) -> None:
    th.manual_seed(3), np.random.seed(3)
    run(trained, 4, n_envs=2)
    after = (th.rand(3), np.random.rand(3))
    th.manual_seed(3), np.random.seed(3)
    assert th.equal(after[0], th.rand(3)) and np.array_equal(after[1], np.random.rand(3))


def test_the_deterministic_policy_draws_no_noise_and_repeats_itself(trained) -> None:
    a = run(trained, 4, n_envs=2, deterministic=True)
    b = run(trained, 4, seed=7, n_envs=4, deterministic=True)
    assert a["lengths"] == b["lengths"]
    np.testing.assert_allclose(a["returns"], b["returns"], rtol=1e-6)


def test_bad_evaluation_arguments_are_refused(trained) -> None:
    with pytest.raises(ValueError, match="at least one evaluation env is needed"):
        evaluate_episodes(trained.policy, [], 5, 0)
    with pytest.raises(ValueError, match="episodes must be >= 1"):
        evaluate_episodes(trained.policy, [PointEnv()], 0, 0)
    with pytest.raises(TypeError, match="VecMonitor does not allow: pass a gymnasium env or a DummyVecEnv"):
        evaluation_envs(VecMonitor(DummyVecEnv([PointEnv])))
    with pytest.raises(ValueError, match="eval_seed must be an integer, got None"):
        PhaseEvalCallback(PointEnv(), eval_seed=None)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- every evaluator runs the protocol
def evaluator_on(env_class: Callable[[], Any], episodes: int, seed: int, monkeypatch: pytest.MonkeyPatch) -> Evaluator:
    monkeypatch.setattr(Evaluator, "_make_env", lambda self: env_class())
    return Evaluator("unused", {}, episodes, seed)


def test_the_callback_the_experiments_and_the_diagnostic_run_the_same_episodes(trained, monkeypatch) -> None:
    protocol = run(trained, 6, seed=40)
    callback = callback_on(trained, UnevenPointEnv(), n_eval_episodes=6, eval_seed=40).evaluate("now")
    experiments = evaluator_on(UnevenPointEnv, 6, 40, monkeypatch).evaluate(trained)
    episodes = rollout(trained, as_vec_env(UnevenPointEnv()), 6, seed=40)
    assert per_episode(callback) == per_episode(experiments) == per_episode(protocol)
    assert [sum(e.rewards.tolist()) for e in episodes] == protocol["returns"]  # summed in step order
    assert [len(e.rewards) for e in episodes] == protocol["lengths"]
    assert [int(e.success) for e in episodes] == protocol["successes"]


def test_one_record_format_and_one_success_key_order(trained, monkeypatch, tmp_path: Path) -> None:
    fields = list(EvaluationRecord.__annotations__)
    callback = callback_on(trained, BothFlagsEnv(max_steps=3), n_eval_episodes=2, log_path=tmp_path / "e.json")
    record = callback.evaluate("now")
    experiments = evaluator_on(lambda: BothFlagsEnv(max_steps=3), 2, 0, monkeypatch).evaluate(trained)
    assert list(experiments) == fields
    where = ["label", "phase", "offline_updates", "warmup_updates", "num_timesteps", "n_updates"]
    assert list(record) == [*where, *fields]
    assert json.loads((tmp_path / "e.json").read_text()) == [record]
    # info["success"] is read before info["is_success"], by every evaluator
    assert record["successes"] == experiments["successes"] == [1, 1]
    assert [e.success for e in rollout(trained, as_vec_env(BothFlagsEnv(max_steps=3)), 2, seed=0)] == [True, True]
    assert success_flag({"is_success": 1}) is True and success_flag({}) is None


def test_every_evaluation_point_starts_from_the_same_states(tmp_path: Path) -> None:
    model = make_model("fql_cfp", offline_steps=4, warmup_steps=2)
    env = UnevenPointEnv()
    callback = PhaseEvalCallback(env, n_eval_episodes=3, eval_freq=3)
    model.learn(6, callback=callback)
    assert [r["label"] for r in callback.records] == ["after_offline", "after_warmup", "online", "online"]
    points = [np.stack(env.starts[i : i + 3]) for i in range(0, len(env.starts), 3)]
    assert len(points) == 4 and all(np.array_equal(points[0], p) for p in points[1:])
    assert len({tuple(start) for start in env.starts[:3]}) == 3  # three different episodes, each repeated


@pytest.mark.parametrize("n_envs", [1, 3])
def test_the_callback_runs_a_dummy_vec_env_side_by_side(trained, n_envs: int) -> None:
    one = callback_on(trained, UnevenPointEnv(), n_eval_episodes=7, eval_seed=3).evaluate("now")
    env = DummyVecEnv([UnevenPointEnv for _ in range(n_envs)])
    many = callback_on(trained, env, n_eval_episodes=7, eval_seed=3).evaluate("now")
    assert one["successes"] == many["successes"] and one["lengths"] == many["lengths"]
    np.testing.assert_allclose(one["returns"], many["returns"], rtol=1e-6)
    assert all(len(e.starts) > 0 for e in env.envs)  # every env ran episodes


def test_the_diagnostic_rolls_out_the_same_episodes_on_more_envs(trained) -> None:
    one = rollout(trained, as_vec_env(UnevenPointEnv()), 7, seed=3)
    many = rollout(trained, DummyVecEnv([UnevenPointEnv, UnevenPointEnv]), 7, seed=3)
    assert [len(e.rewards) for e in one] == [len(e.rewards) for e in many]
    ends = [[(e.success, e.terminated, e.truncated) for e in episodes] for episodes in (one, many)]
    assert ends[0] == ends[1]
    for a, b in zip(one, many):
        np.testing.assert_allclose(a.actions, b.actions, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(a.observations, b.observations, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("evaluator", ["callback", "experiments", "diagnostic"])
def test_evaluating_leaves_every_training_stream_alone(evaluator: str, monkeypatch) -> None:
    """The global torch, numpy and Python generators and the replay buffer's samplers: the next training draws."""
    model = make_model("qcfql", offline_steps=3, seed=5)
    model.pretrain()
    model.learn(2)  # an online replay buffer with its samplers in use
    before = capture_rng_state(model.replay_buffer)
    if evaluator == "callback":
        callback_on(model, UnevenPointEnv(), n_eval_episodes=3).evaluate("now")
    elif evaluator == "experiments":
        evaluator_on(UnevenPointEnv, 3, 9, monkeypatch).evaluate(model)
    else:
        rollout(model, as_vec_env(UnevenPointEnv()), 3, seed=9)
    after = capture_rng_state(model.replay_buffer)
    assert th.equal(before.pop("torch"), after.pop("torch"))
    np.testing.assert_equal(before, after)  # numpy, Python, the buffer's samplers
