"""Save -> load -> identical actions for the same noise, mid-way through every phase, for all eight variants."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from helpers import PointEnv, make_dataset, make_model

from sb3_cfp import ALGORITHMS


def _state(model) -> dict[str, th.Tensor]:
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


def _same_actions(model, loaded, obs: np.ndarray) -> None:
    th.manual_seed(123)
    a, _ = model.predict(obs)
    th.manual_seed(123)
    b, _ = loaded.predict(obs)
    np.testing.assert_array_equal(a, b)


def _reload(model, tmp_path, **kwargs):
    path = tmp_path / "model.zip"
    model.save(path)
    return type(model).load(path, env=PointEnv(), dataset=make_dataset(4), **kwargs)


PHASES = ["offline", "warmup", "online"]


@pytest.mark.parametrize("key", sorted(ALGORITHMS))
@pytest.mark.parametrize("phase", PHASES)
def test_save_load_mid_phase(key: str, phase: str, tmp_path) -> None:
    model = make_model(key, offline_steps=6, warmup_steps=4)
    if phase == "warmup" and model.paradigm != "cfp":
        pytest.skip("O2O has no warm-up phase")
    model.pretrain(steps=3)
    if phase in ("warmup", "online"):
        model.pretrain()
    if phase == "warmup":
        model.reset_critic_and_warmup(steps=2)
    if phase == "online":
        model.learn(7)  # with horizon 3: the last chunk is partly executed
    loaded = _reload(model, tmp_path)
    assert loaded.phase == model.phase == phase
    assert (loaded.offline_updates, loaded.warmup_updates, loaded.critic_reset_done) == (
        model.offline_updates,
        model.warmup_updates,
        model.critic_reset_done,
    )
    state, loaded_state = _state(model), _state(loaded)
    assert all(th.equal(state[k], loaded_state[k]) for k in state)
    for name in ("actor_optimizer", "critic_optimizer"):
        a = getattr(model.policy, name).state_dict()["state"]
        b = getattr(loaded.policy, name).state_dict()["state"]
        assert a.keys() == b.keys()
        assert all(th.equal(a[i][k], b[i][k]) for i in a for k in a[i])
    _same_actions(model, loaded, np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32))
    # the resumed model finishes the interrupted phase without repeating or skipping anything
    loaded.learn(3, reset_num_timesteps=False)
    assert loaded.offline_updates == 6
    assert loaded.warmup_updates == (4 if model.paradigm == "cfp" else 0)


@pytest.mark.parametrize("key", [k for k in sorted(ALGORITHMS) if not k.startswith("fql")])
def test_half_executed_chunk_survives_save(key: str, tmp_path) -> None:
    model = make_model(key, offline_steps=2, warmup_steps=1, horizon=4)
    model.learn(6)  # 6 = 4 + 2: the second chunk has 2 actions left (episodes last 30 steps)
    queue = model._rollout_queue
    assert queue is not None and int(queue.cursor[0]) == 2
    loaded = _reload(model, tmp_path, force_reset=False)  # SB3: continue the same episode
    np.testing.assert_array_equal(loaded._rollout_queue.actions, queue.actions)
    th.manual_seed(7)
    a_model = [model._sample_action(0)[0] for _ in range(3)]
    th.manual_seed(7)
    a_loaded = [loaded._sample_action(0)[0] for _ in range(3)]
    np.testing.assert_array_equal(np.array(a_model), np.array(a_loaded))
    # the first two come from the saved chunk without sampling
    np.testing.assert_allclose(a_model[0][0], queue.actions[0, 2], atol=1e-6)
    np.testing.assert_allclose(a_model[1][0], queue.actions[0, 3], atol=1e-6)


def test_saved_zip_excludes_offline_data(tmp_path) -> None:
    model = make_model("fql_cfp", offline_steps=2)
    model.learn(2)
    model.save(tmp_path / "m.zip")
    assert (tmp_path / "m.zip").stat().st_size < 200_000
    loaded = type(model).load(tmp_path / "m.zip", env=PointEnv())
    with pytest.raises(ValueError, match="needs offline data"):
        loaded.learn(2)


def test_saved_zip_holds_no_path_of_the_training_machine(tmp_path) -> None:
    """The last checkpoint's path (named by the divergence error) stays with the process: a saved file moved to
    another machine carries no path of the one that trained it."""
    import zipfile

    from sb3_cfp.common.callbacks import Checkpoint

    model = make_model("fql", offline_steps=4)
    model.learn(2, callback=Checkpoint(tmp_path / "checkpoints", every=2))
    assert model.last_checkpoint is not None and str(tmp_path) in model.last_checkpoint
    model.save(tmp_path / "m.zip")
    with zipfile.ZipFile(tmp_path / "m.zip") as archive:
        assert all(str(tmp_path).encode() not in archive.read(name) for name in archive.namelist())
    assert type(model).load(tmp_path / "m.zip", env=PointEnv()).last_checkpoint is None
