"""All eight variants run offline -> (warm-up) -> online, on one env and on a 2-env VecEnv."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import PointEnv, make_model
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_cfp import ALGORITHMS


@pytest.mark.parametrize("key", sorted(ALGORITHMS))
def test_all_phases(key: str) -> None:
    model = make_model(key)
    assert model.phase == "offline"
    model.learn(20)
    assert model.phase == "online"
    assert model.offline_updates == 6
    assert model.warmup_updates == (4 if model.paradigm == "cfp" else 0)
    assert model.num_timesteps == 20
    assert model._n_updates == 6 + model.warmup_updates + 20
    mean_reward, _ = evaluate_policy(model, model.get_env(), n_eval_episodes=2)
    assert np.isfinite(mean_reward)


@pytest.mark.parametrize("key", ["fql_cfp", "qcfql_cfp", "qc"])
def test_two_env_vecenv(key: str) -> None:
    env = DummyVecEnv([lambda: PointEnv(max_steps=7), lambda: PointEnv(max_steps=9)])
    model = make_model(key, env=env)
    model.learn(40)
    assert model.num_timesteps == 40
    assert model.replay_buffer.online_rows() == 20


def test_manual_phases_then_learn() -> None:
    model = make_model("fql_cfp", offline_steps=8, warmup_steps=6)
    model.pretrain_bc(steps=3)
    assert model.phase == "offline" and model.offline_updates == 3
    model.pretrain_bc()
    assert model.phase == "warmup"
    model.reset_critic_and_warmup(steps=2)
    assert model.phase == "warmup" and model.warmup_updates == 2
    model.learn(5)
    assert model.warmup_updates == 6 and model.phase == "online"
    with pytest.raises(RuntimeError, match="offline phase is over"):
        model.pretrain_bc()


def test_warmup_zero_and_callback_override() -> None:
    from sb3_cfp import ResetCriticAndWarmup

    model = make_model("qcfql_cfp", warmup_steps=50)
    model.learn(5, callback=[ResetCriticAndWarmup(warmup_steps=0)])
    assert model.warmup_updates == 0 and model.critic_reset_done and model.phase == "online"


def test_learning_starts_delays_updates_never_random_actions() -> None:
    model = make_model("fql", learning_starts=10)

    def no_uniform_sampling(*args, **kwargs):
        raise AssertionError("uniform random actions must not replace the pretrained policy")

    model.action_space.sample = no_uniform_sampling
    model.learn(12)
    assert model._n_updates == 6 + 2  # SB3 trains once num_timesteps > learning_starts
    assert model.replay_buffer.online_rows() == 12
