"""The divergence guard, learning-rate schedules and callbacks in every phase, the evaluation protocol callback,
VecNormalize refusal and sharded offline data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch as th
from helpers import PointEnv, make_dataset, make_model
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_cfp
from sb3_cfp import ALGORITHMS
from sb3_cfp.common.callbacks import Checkpoint, PhaseCallback, PhaseEvalCallback
from sb3_cfp.common.objective import DivergenceError
from sb3_cfp.datasets import DatasetSource, OfflineDataset, register_source


def _poison(model, at_update: int, field: str = "rewards") -> None:
    """Make the replay buffer return a batch with a NaN in ``field`` from overall update ``at_update`` on."""
    sample = model.replay_buffer.sample

    def poisoned(*args, **kwargs):
        batch = sample(*args, **kwargs)
        if model._n_updates + 1 >= at_update:
            value = getattr(batch, field).clone()
            value.view(-1)[0] = float("nan")
            batch = batch._replace(**{field: value})
        return batch

    model.replay_buffer.sample = poisoned


@pytest.mark.parametrize("key", sorted(ALGORITHMS))
def test_nan_in_a_batch_stops_training_and_keeps_the_last_checkpoint(tmp_path: Path, key: str) -> None:
    model = make_model(key, offline_steps=10, warmup_steps=6)
    model.ensure_offline_data()
    field = "rewards" if not key.endswith("_cfp") else "observations"  # CFP offline trains no critic
    _poison(model, at_update=8, field=field)
    with pytest.raises(DivergenceError) as info:
        model.learn(5, callback=Checkpoint(tmp_path, every=3))
    message = str(info.value)
    good = tmp_path / "0-offline-000000000006"
    assert "offline update 8" in message and "not applied" and str(good) in message
    assert ("critic_loss" if field == "rewards" else "bc") in message
    assert model.offline_updates == 7 and all(th.isfinite(p).all() for p in model.policy.parameters())
    restored = sb3_cfp.load(good / "model.zip", env=PointEnv(), dataset=make_dataset(4))  # intact and loadable
    assert restored.offline_updates == 6


def test_divergence_guard_can_be_switched_off() -> None:
    model = make_model("fql", divergence_guard=False)
    model.ensure_offline_data()
    _poison(model, at_update=1)
    model.pretrain(steps=2)  # trains on, silently (the user asked for it)
    assert not all(th.isfinite(p).all() for p in model.policy.critic.parameters())


def test_learning_rate_schedule_applies_in_every_phase() -> None:
    model = make_model("fql_cfp", offline_steps=10, warmup_steps=10, learning_rate=lambda progress: 1e-3 * progress)
    model.pretrain_bc(steps=5)
    assert model.policy.actor_optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 * (1 - 4 / 10))
    model.pretrain_bc()
    model.reset_critic_and_warmup(steps=5)
    assert model.policy.critic_optimizer.param_groups[0]["lr"] == pytest.approx(1e-3 * (1 - 4 / 10))
    model.learn(4)  # online: SB3's progress (1 - num_timesteps / total), 0 at the last update
    assert model._current_progress_remaining == 0.0 and model.policy.actor_optimizer.param_groups[0]["lr"] == 0.0


class CountUpdates(PhaseCallback):
    def __init__(self, stop_at: int | None = None) -> None:
        super().__init__()
        self.seen: list[tuple[str, int, int]] = []
        self.ends: list[str] = []
        self.stop_at = stop_at

    def _on_update(self) -> bool:
        self.seen.append((str(self.model.phase), self.model.offline_updates, self.model.warmup_updates))
        return self.stop_at is None or len(self.seen) < self.stop_at

    def _on_phase_end(self, phase: str) -> bool:
        self.ends.append(phase)
        return True


def test_callbacks_observe_offline_and_warmup_updates() -> None:
    model = make_model("qcfql_cfp", offline_steps=4, warmup_steps=3)
    callback = CountUpdates()
    model.learn(2, callback=callback)
    phases = [phase for phase, _, _ in callback.seen]
    assert phases == ["offline"] * 4 + ["warmup"] * 3 + ["online"] * 2
    assert callback.seen[3] == ("offline", 4, 0) and callback.seen[6] == ("warmup", 4, 3)
    assert callback.ends == ["offline", "warmup"]


def test_a_callback_can_stop_training_in_the_offline_phase() -> None:
    model = make_model("fql", offline_steps=50)
    model.learn(10, callback=CountUpdates(stop_at=5))
    assert model.offline_updates == 5 and model.phase == "offline" and model.num_timesteps == 0


@pytest.mark.parametrize("key", ["fql", "qc_cfp"])
def test_phase_eval_callback_follows_the_protocol(tmp_path: Path, key: str) -> None:
    model = make_model(key, offline_steps=4, warmup_steps=2)
    callback = PhaseEvalCallback(PointEnv(max_steps=5), n_eval_episodes=3, eval_freq=4, log_path=tmp_path / "e.json")
    model.learn(8, callback=callback)
    labels = [r["label"] for r in callback.records]
    expected = ["after_offline"] + (["after_warmup"] if key.endswith("_cfp") else []) + ["online", "online"]
    assert labels == expected
    assert [r["num_timesteps"] for r in callback.records][-2:] == [4, 8]
    assert all(len(r["successes"]) == 3 and 0.0 <= r["success_rate"] <= 1.0 for r in callback.records)
    assert all(r["lengths"] == [5, 5, 5] or min(r["lengths"]) <= 5 for r in callback.records)
    import json

    assert json.loads((tmp_path / "e.json").read_text()) == callback.records


@pytest.mark.parametrize("key", ["fql_cfp", "qc"])
@pytest.mark.parametrize("n_envs", [1, 2])
def test_evaluations_do_not_change_training(key: str, n_envs: int) -> None:
    """Evaluating (on one env or side by side) leaves the random streams of training as they were."""

    def trained(callback: PhaseEvalCallback | None) -> list[th.Tensor]:
        model = make_model(key, offline_steps=4, warmup_steps=2, seed=3, learning_starts=2)
        model.learn(8, callback=callback)
        return [p.detach().clone() for p in model.policy.parameters()]

    env = DummyVecEnv([lambda: PointEnv(max_steps=5)] * n_envs)
    callback = PhaseEvalCallback(env, n_eval_episodes=3, eval_freq=3, eval_seed=7)
    evaluated, plain = trained(callback), trained(None)
    assert len(callback.records) >= 3
    assert all(th.equal(a, b) for a, b in zip(evaluated, plain))


def test_vecnormalize_is_refused() -> None:
    env = VecNormalize(DummyVecEnv([PointEnv]))
    with pytest.raises(ValueError, match="does not support VecNormalize"):
        ALGORITHMS["fql"]("MlpPolicy", env, dataset=make_dataset(2))
    model = make_model("fql")
    with pytest.raises(ValueError, match="does not support VecNormalize"):
        model.set_env(VecNormalize(DummyVecEnv([PointEnv])))


# --------------------------------------------------------------------------------------------------------------------
# Sharded offline data
# --------------------------------------------------------------------------------------------------------------------

SHARD_SIZE = 1000
LOADS: list[int | None] = []


def _shard(index: int) -> OfflineDataset:
    rng = np.random.default_rng(index)
    obs = rng.normal(size=(SHARD_SIZE, 4)).astype(np.float32)
    obs[:, 0] = 100.0 + index  # marks offline rows (and the shard)
    ends = (np.arange(SHARD_SIZE) % 25 == 24).astype(np.float32)
    return OfflineDataset(
        observations=obs,
        actions=rng.uniform(-1, 1, (SHARD_SIZE, 2)).astype(np.float32),
        rewards=-np.ones(SHARD_SIZE, np.float32),
        next_observations=obs + 0.1,
        terminals=ends,
        masks=np.ones(SHARD_SIZE, np.float32),
        name=f"shard-{index}",
    )


def load_test_shards(name: str, shard: int | None = None) -> OfflineDataset:
    LOADS.append(shard)
    if shard is not None:
        return _shard(shard)
    parts = [_shard(i) for i in range(3)]
    return OfflineDataset(**{k: np.concatenate([getattr(p, k) for p in parts]) for k in parts[0].to_dict()})


def count_test_shards(name: str) -> int:
    return 3


register_source(
    DatasetSource(
        "test-shards",
        lambda name: name.startswith("test-shards:"),
        f"{__name__}:load_test_shards",
        "test-shards:x",
        shard_counter=f"{__name__}:count_test_shards",
    )
)


def _offline_fraction(model) -> float:
    batch = model.replay_buffer.sample(4000, source="all")
    return float((batch.observations[:, 0] >= 100.0).float().mean())


@pytest.mark.parametrize(("interval", "expected"), [(1, 0.5), (None, 0.75)])
def test_shard_semantics(interval: int | None, expected: float) -> None:
    """3 shards of 1000 transitions + 1000 online transitions: the reference's one-shard buffer gives an offline
    fraction near 0.5 online, all shards near 0.75."""
    LOADS.clear()
    model = ALGORITHMS["fql"](
        "MlpPolicy", PointEnv(), dataset="test-shards:x", offline_steps=2, offline_shard_interval=interval,
        batch_size=8, policy_kwargs=dict(net_arch=[8]), seed=0, buffer_size=2000, learning_starts=1000,
    )  # fmt: skip
    model.pretrain()
    if interval is not None:
        assert LOADS == [0, 1, 2]  # rotated after every update here, one shard in memory
        assert model.replay_buffer.offline_size == SHARD_SIZE and model.offline_shard == 2
    else:
        assert LOADS == [None] and model.replay_buffer.offline_size == 3 * SHARD_SIZE
    model.learn(1000)
    assert abs(_offline_fraction(model) - expected) < 0.04


def test_ogbench_shards_load_one_at_a_time(ogbench_data_dir: Path, tmp_path: Path) -> None:
    pytest.importorskip("ogbench")
    import shutil

    from sb3_cfp.sources.ogbench.load import count_shards, load_ogbench

    for name in ("shard_00.npz", "shard_01.npz"):
        shutil.copy(ogbench_data_dir / "cube-double-play-v0.npz", tmp_path / name)
    env_id = "cube-double-play-singletask-task2-v0"
    assert count_shards(env_id, dataset_dir=tmp_path) == 2 and count_shards(env_id, dataset_dir=ogbench_data_dir) == 1
    assert len(load_ogbench(env_id, dataset_dir=tmp_path, shard=1)) == 400
    assert len(load_ogbench(env_id, dataset_dir=tmp_path)) == 800
    with pytest.raises(ValueError, match="shard 2 requested, but the data hold 2 shard"):
        load_ogbench(env_id, dataset_dir=tmp_path, shard=2)


@pytest.mark.slow
def test_the_compiled_update_refuses_a_non_finite_update_without_applying_it() -> None:
    model = make_model("fql", offline_steps=10, compile_update=True)
    model.ensure_offline_data()
    model.pretrain(steps=3)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    adam = {k: v.clone() for k, v in model.policy.critic_optimizer.state[model.policy.critic.net.output.weight].items()}
    _poison(model, at_update=4)
    with pytest.raises(DivergenceError, match="non-finite critic_loss.*offline update 4.*not applied"):
        model.pretrain(steps=2)
    assert model.compile_update is True and model._compiled_update is not None  # the compiled graph refused it
    after = model.policy.state_dict()
    assert all(th.equal(before[k], after[k]) for k in before)  # actor, critic, target: nothing changed
    state = model.policy.critic_optimizer.state[model.policy.critic.net.output.weight]
    assert all(th.equal(adam[k], state[k]) for k in adam)  # nor did Adam's moments or its step count
    model.replay_buffer.sample = type(model.replay_buffer).sample.__get__(model.replay_buffer)
    model.pretrain(steps=1)  # a clean batch afterwards is applied again
    assert not th.equal(before["critic.net.output.weight"], model.policy.state_dict()["critic.net.output.weight"])
