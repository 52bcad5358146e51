"""End to end on OGBench data the project generates: every variant through all its phases on cube-double."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.callbacks import EvalCallback

from sb3_cfp import ALGORITHMS, FQL_CFP

ENV_ID = "cube-double-play-singletask-task2-v0"


@pytest.mark.parametrize("key", sorted(ALGORITHMS))
def test_variant_end_to_end_on_ogbench(key: str, ogbench_data_dir) -> None:
    cls = ALGORITHMS[key]
    kwargs = dict(warmup_steps=3) if cls.paradigm == "cfp" else {}
    if key in ("qc", "qc_cfp"):
        kwargs["num_samples"] = 4
    model = cls(
        "MlpPolicy",
        ENV_ID,
        dataset_kwargs={"dataset_dir": str(ogbench_data_dir)},
        offline_steps=4,
        batch_size=16,
        policy_kwargs=dict(net_arch=[16, 16]),
        seed=0,
        **kwargs,
    )
    model.learn(12)
    assert model.phase == "online" and model.num_timesteps == 12
    assert model.replay_buffer.offline_size == 400  # 2 episodes x 200 transitions, kept beside online data
    assert model.observation_space.shape == (37,) and model.action_space.shape == (5,)


def test_fql_cfp_eval_callback_reports_success(ogbench_data_dir, tmp_path) -> None:
    model = FQL_CFP(
        "MlpPolicy",
        ENV_ID,
        dataset_kwargs={"dataset_dir": str(ogbench_data_dir)},
        offline_steps=3,
        warmup_steps=2,
        batch_size=16,
        policy_kwargs=dict(net_arch=[16, 16]),
        seed=0,
    )
    from sb3_cfp.sources.ogbench.env import make_ogbench_env

    eval_cb = EvalCallback(
        make_ogbench_env(ENV_ID, max_episode_steps=10),
        eval_freq=5,
        n_eval_episodes=2,
        log_path=str(tmp_path),
        verbose=0,
    )
    model.learn(10, callback=eval_cb)
    data = np.load(tmp_path / "evaluations.npz")
    assert "successes" in data.files and data["successes"].shape == (2, 2)
