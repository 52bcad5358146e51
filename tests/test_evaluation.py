"""The batched evaluation protocol (sb3_cfp.common.evaluation): an episode depends on the policy and its seed only."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from helpers import PointEnv, make_model

from sb3_cfp.common.evaluation import evaluate_episodes

KEYS = ["fql", "qc", "qcfql", "qcfql_nstep"]


class UnevenPointEnv(PointEnv):
    """PointEnv whose time limit depends on the reset seed, so that side-by-side episodes end at different steps."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):  # type: ignore[override]
        self.max_steps = 4 + (seed or 0) % 9
        return super().reset(seed=seed, options=options)


@pytest.fixture(scope="module", params=KEYS)
def trained(request: pytest.FixtureRequest):
    model = make_model(request.param, offline_steps=20)
    model.pretrain()
    return model


def run(model, episodes: int, seed: int = 7, n_envs: int = 1, **kwargs) -> dict:
    return evaluate_episodes(model.policy, UnevenPointEnv, episodes, seed, n_envs=n_envs, **kwargs)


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
    for key in ("successes", "returns", "lengths"):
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
    assert a["returns"] == b["returns"]


def test_too_few_envs_are_refused(trained) -> None:
    with pytest.raises(ValueError, match="3 evaluation envs are needed, 1 were given"):
        run(trained, 5, n_envs=3, envs=[PointEnv()])
