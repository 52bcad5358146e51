"""Open-loop action queue: per-env queues, reset at episode ends, predict() state."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from helpers import PointEnv, make_model
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_cfp.common.chunking import ActionQueue


def test_queue_push_pop_reset() -> None:
    q = ActionQueue.empty(2, 3, 1)
    assert q.needs_chunk().all()
    with pytest.raises(RuntimeError):
        q.pop()
    q.push(np.array([True, True]), np.arange(6, dtype=np.float32).reshape(2, 3, 1))
    np.testing.assert_array_equal(q.pop()[:, 0], [0, 3])
    q.reset(np.array([False, True]))
    np.testing.assert_array_equal(q.needs_chunk(), [False, True])
    q.push(np.array([False, True]), np.full((1, 3, 1), 9.0, np.float32))
    np.testing.assert_array_equal(q.pop()[:, 0], [1, 9])


def test_per_env_queue_reset_at_episode_end_in_two_env_vecenv() -> None:
    """Env 0 ends its episodes every 4 steps, env 1 every 6: each queue restarts at its own episode start."""
    env = DummyVecEnv([lambda: PointEnv(max_steps=4), lambda: PointEnv(max_steps=6)])
    model = make_model("qcfql", env=env, horizon=3, offline_steps=1)
    model.ensure_offline_data()
    model._setup_learn(100)
    starts = []  # per step: did each env start a new chunk?
    for _ in range(12):
        action, buffer_action = model._sample_action(0, n_envs=2)
        new_obs, rewards, dones, infos = env.step(action)
        starts.append([int(c) == 1 for c in model._rollout_queue.cursor])
        model._store_transition(model.replay_buffer, buffer_action, new_obs, rewards, dones, infos)
    starts = np.array(starts)
    # env 0 (episodes of 4): chunks of 3 start at 0, 3 (cut at 4), 4, 7 (cut at 8), 8, 11
    np.testing.assert_array_equal(np.flatnonzero(starts[:, 0]), [0, 3, 4, 7, 8, 11])
    # env 1 (episodes of 6): 0, 3, 6, 9
    np.testing.assert_array_equal(np.flatnonzero(starts[:, 1]), [0, 3, 6, 9])


def test_predict_carries_queue_state() -> None:
    model = make_model("qc", horizon=3)
    obs = np.zeros((2, 4), np.float32)
    th.manual_seed(0)
    a0, state = model.predict(obs)
    a1, state = model.predict(obs + 5.0, state=state)  # same chunk continues: obs are ignored
    a2, state = model.predict(obs, state=state)
    np.testing.assert_array_equal(state.cursor, [3, 3])
    np.testing.assert_allclose(np.stack([a0, a1, a2], 1), model.policy.unscale_action(state.actions), atol=1e-6)
    a3, state = model.predict(obs, state=state, episode_start=np.array([True, False]))
    np.testing.assert_array_equal(state.cursor, [1, 1])
    single, s = model.predict(np.zeros(4, np.float32))
    assert single.shape == (2,) and s.n_envs == 1
