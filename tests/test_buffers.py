"""Chunk sampler and prefill semantics against brute-force references."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from helpers import PointEnv, make_dataset

from sb3_cfp import QCFQL
from sb3_cfp.common.buffers import ChunkReplayBuffer, chunk_statistics
from sb3_cfp.datasets import OfflineDataset

GAMMA = 0.9


def _episodes_dataset(lengths: list[int], seed: int = 0, success_at: dict | None = None) -> OfflineDataset:
    rng = np.random.default_rng(seed)
    n = sum(lengths)
    terminals = np.zeros(n, np.float32)
    terminals[np.cumsum(lengths) - 1] = 1
    masks = np.ones(n, np.float32)
    for idx in (success_at or {}).values():
        masks[idx] = 0.0
    obs = rng.normal(size=(n, 3)).astype(np.float32)
    return OfflineDataset(
        observations=obs,
        actions=rng.uniform(-1, 1, (n, 2)).astype(np.float32),
        rewards=rng.normal(size=n).astype(np.float32),
        next_observations=obs + 100.0,
        terminals=terminals,
        masks=masks,
    )


def _buffer(
    horizon: int, n_envs: int = 1, size: int = 100, action_high: float = 1.0, **kwargs: bool
) -> ChunkReplayBuffer:
    return ChunkReplayBuffer(
        size,
        spaces.Box(-np.inf, np.inf, (3,), np.float32),
        spaces.Box(-action_high, action_high, (2,), np.float32),
        device="cpu",
        n_envs=n_envs,
        horizon=horizon,
        gamma=GAMMA,
        **kwargs,
    )


def _brute_force(stream: list[dict], start: int, horizon: int) -> dict:
    """Walk the chronological stream from ``start``; a step is valid if no episode ended strictly before it."""
    valid, reward, mask, ended = [], 0.0, 1.0, False
    last = None
    for i in range(horizon):
        valid.append(0.0 if ended or start + i >= len(stream) else 1.0)
        if valid[-1]:
            tr = stream[start + i]
            reward += GAMMA**i * tr["r"]
            mask = min(mask, tr["m"])
            last = tr
            ended = ended or tr["end"]
    return {"valid": np.array(valid), "reward": reward, "mask": mask, "next_obs": last["next_obs"]}


def test_chunk_statistics_hand_computed() -> None:
    rewards = np.array([[1.0, 2.0, 3.0]])
    masks = np.array([[1.0, 0.0, 1.0]])
    terminals = np.array([[0.0, 1.0, 0.0]])
    sums, cum_masks, valid = chunk_statistics(rewards, masks, terminals, 0.5)
    np.testing.assert_allclose(sums, [[1.0, 2.0, 2.75]])
    np.testing.assert_allclose(cum_masks, [[1.0, 0.0, 0.0]])
    np.testing.assert_allclose(valid, [[1.0, 1.0, 0.0]])  # the terminal step itself is valid


@pytest.mark.parametrize("horizon", [1, 3, 5])
def test_offline_chunks_match_brute_force(horizon: int) -> None:
    lengths = [4, 1, 7, 2, 6]
    data = _episodes_dataset(lengths, success_at={"a": 2, "b": 9})
    buffer = _buffer(horizon)
    buffer.prefill(data)
    stream = [
        {
            "r": data.rewards[i],
            "m": data.masks[i],
            "end": bool(data.terminals[i]),
            "next_obs": data.next_observations[i],
        }
        for i in range(len(data))
    ]
    starts = np.arange(len(data))
    obs, actions, next_obs, rewards, masks, valid = buffer._offline_chunks(starts)
    for s in starts:
        ref = _brute_force(stream, s, horizon)
        np.testing.assert_array_equal(valid[s], ref["valid"])
        np.testing.assert_array_equal(obs[s], data.observations[s])
        for i in np.flatnonzero(ref["valid"]):
            np.testing.assert_array_equal(actions[s, i], data.actions[s + i])
        if ref["valid"][-1]:
            assert rewards[s] == pytest.approx(ref["reward"], rel=1e-5)
            assert masks[s] == ref["mask"]
            np.testing.assert_array_equal(next_obs[s], ref["next_obs"])
    # a chunk that crosses an episode end before its last step is invalid at the end (dropped by the critic)
    if horizon > 1:
        assert valid[2, -1] == 0.0 and valid[4, -1] == 0.0


@pytest.mark.parametrize("horizon", [1, 3])
def test_offline_chunk_tables_follow_the_data(horizon: int) -> None:
    """The per-chunk statistics computed once at the first offline batch equal those of each batch's own rows, and a
    new prefill (the next shard) replaces them."""
    buffer = _buffer(horizon)
    for seed, lengths in ((0, [4, 1, 7]), (1, [2, 9, 3, 5])):
        data = _episodes_dataset(lengths, seed=seed)
        buffer.prefill(data)
        starts = np.arange(len(data))
        rows = np.minimum(starts[:, None] + np.arange(horizon), len(data) - 1)
        sums, masks, valid = chunk_statistics(
            data.rewards[rows], data.masks[rows], buffer.offline_terminals[rows], GAMMA
        )
        _, _, next_obs, got_sums, got_masks, got_valid = buffer._offline_chunks(starts)
        np.testing.assert_array_equal(got_sums, sums[:, -1])
        np.testing.assert_array_equal(got_masks, masks[:, -1])
        np.testing.assert_array_equal(got_valid, valid)
        np.testing.assert_array_equal(next_obs, data.next_observations[rows[:, -1]])


@pytest.mark.parametrize("horizon", [1, 3])
def test_online_ring_two_envs_with_wraparound(horizon: int) -> None:
    rng = np.random.default_rng(1)
    size_rows = 7
    # random obs with next_obs = obs + 1 are not a continuous stream: compare with the brute force on dones alone
    buffer = _buffer(horizon, n_envs=2, size=2 * size_rows, check_continuity=False)
    history: list[list[dict]] = [[], []]
    for _ in range(19):
        obs = rng.normal(size=(2, 3)).astype(np.float32)
        next_obs = obs + 1.0
        action = rng.uniform(-1, 1, (2, 2)).astype(np.float32)
        reward = rng.normal(size=2).astype(np.float32)
        done = rng.random(2) < 0.3
        truncated = done & (rng.random(2) < 0.5)
        infos = [{"TimeLimit.truncated": bool(t)} for t in truncated]
        buffer.add(obs, next_obs, action, reward, done, infos)
        for e in range(2):
            history[e].append(
                {
                    "r": reward[e],
                    "m": 0.0 if done[e] and not truncated[e] else 1.0,
                    "end": bool(done[e]),
                    "next_obs": next_obs[e],
                    "obs": obs[e],
                    "a": action[e],
                }
            )
    assert buffer.full
    for e in range(2):
        stream = history[e][-size_rows:]  # chronological, oldest first; the ring starts at buffer.pos
        for k in range(size_rows):
            row = (buffer.pos + k) % size_rows
            obs, actions, next_obs, rewards, masks, valid = buffer._online_chunks(np.array([row]), np.array([e]))
            ref = _brute_force(stream, k, horizon)
            np.testing.assert_array_equal(valid[0], ref["valid"])
            np.testing.assert_array_equal(obs[0], stream[k]["obs"])
            if ref["valid"][-1]:
                assert rewards[0] == pytest.approx(ref["reward"], rel=1e-5)
                assert masks[0] == ref["mask"]
                np.testing.assert_array_equal(next_obs[0], ref["next_obs"])
                np.testing.assert_array_equal(actions[0, -1], stream[k + horizon - 1]["a"])


def test_prefill_ogbench_semantics_and_offline_kept() -> None:
    """OGBench: terminals = trajectory ends (valid cut, bootstrap kept), masks = 0 on success states."""
    data = _episodes_dataset([5, 5], success_at={"s": 2})
    buffer = _buffer(horizon=3, size=4)
    buffer.prefill(data)
    assert buffer.offline_size == 10 and buffer.size() == 10
    _, _, _, _, masks, valid = buffer._offline_chunks(np.array([0, 2, 3, 4]))
    assert masks[0] == 0.0  # steps 0..2 pass through the success state at 2 -> no bootstrap
    assert masks[1] == 0.0
    assert masks[2] == 1.0 and valid[2, -1] == 0.0  # 3,4 | 5: crosses the trajectory end
    np.testing.assert_array_equal(valid[3], [1, 0, 0])
    # online data never overwrite the offline segment, even when the ring wraps
    for _ in range(9):
        buffer.add(np.zeros((1, 3)), np.ones((1, 3)), np.zeros((1, 2)), np.zeros(1), np.zeros(1), [{}])
    np.testing.assert_array_equal(buffer.offline_observations, data.observations)
    assert buffer.size() == 10 + 4
    batch = buffer.sample(64, source="offline")
    assert isinstance(batch.observations, th.Tensor) and batch.actions.shape == (64, 3, 2)


def test_prefill_scales_actions_and_forces_final_end() -> None:
    data = _episodes_dataset([6])
    data.terminals[:] = 0.0
    buffer = _buffer(horizon=2, action_high=2.0)
    scaled = data.actions.copy()
    data.actions = data.actions * 2.0  # env actions in [-2, 2]
    buffer.prefill(data)
    np.testing.assert_allclose(buffer.offline_actions, scaled, atol=1e-6)
    assert buffer.offline_terminals[-1] == 1.0


def test_sampling_mixture_and_errors() -> None:
    data = _episodes_dataset([50])
    buffer = _buffer(horizon=1, size=200)
    with pytest.raises(RuntimeError, match="empty"):
        buffer.sample(4)
    buffer.prefill(data)
    with pytest.raises(RuntimeError, match="no online data"):
        buffer.sample(4, source="online")
    for _ in range(50):
        buffer.add(np.full((1, 3), 7.0), np.ones((1, 3)), np.zeros((1, 2)), np.zeros(1), np.zeros(1), [{}])
    np.random.seed(0)
    frac_online = np.mean([(buffer.sample(256).observations[:, 0] == 7.0).float().mean().item() for _ in range(20)])
    assert 0.45 < frac_online < 0.55  # uniform over 50 offline + 50 online transitions
    buffer.offline_ratio = 0.75
    assert (buffer.sample(100).observations[:, 0] == 7.0).sum().item() == 25
    with pytest.raises(ValueError, match="source"):
        buffer.sample(4, source="nope")


def test_close_open_episodes_after_learn() -> None:
    model = QCFQL(
        "MlpPolicy",
        env=PointEnv(),
        dataset=make_dataset(2),
        horizon=3,
        offline_steps=2,
        batch_size=8,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
    )
    buffer = model.replay_buffer
    assert not buffer.close_open_episodes()  # empty
    model.learn(7)
    newest = buffer.pos - 1
    assert buffer.dones[newest, 0] == 0
    assert buffer.close_open_episodes()
    assert buffer.dones[newest, 0] == 1 and buffer.timeouts[newest, 0] == 1
    assert buffer.online_masks()[newest, 0] == 1.0  # truncation: still bootstraps
    assert not buffer.close_open_episodes()  # already closed


def _add_episode(buffer: ChunkReplayBuffer, start: float, steps: int) -> None:
    """``steps`` continuing transitions (next_obs of one step is the obs of the next), no episode end."""
    for t in range(steps):
        obs = np.full((1, 3), start + t, np.float32)
        buffer.add(obs, obs + 1.0, np.zeros((1, 2)), np.ones(1), np.zeros(1), [{}])


@pytest.mark.parametrize("check_continuity", [True, False])
def test_chunk_does_not_join_two_learn_calls(check_continuity: bool) -> None:
    """learn(3); learn(4) stores 3 steps of episode A without an end, then episode B (the env was reset)."""
    buffer = _buffer(horizon=5, check_continuity=check_continuity)
    _add_episode(buffer, 0.0, 3)
    _add_episode(buffer, 100.0, 4)
    _, _, next_obs, _, masks, valid = buffer._online_chunks(np.array([1]), np.array([0]))
    if check_continuity:
        np.testing.assert_array_equal(valid[0], [1, 1, 0, 0, 0])
        assert buffer.dones[2, 0] == 1 and buffer.timeouts[2, 0] == 1  # A's last step: a truncation
        assert buffer.online_masks()[2, 0] == 1.0  # still bootstraps from s_3 of episode A
    else:  # the bug the check prevents: the chunk runs from A into B
        np.testing.assert_array_equal(valid[0], [1, 1, 1, 1, 1])
        assert next_obs[0, 0] == 103.0


def test_continuing_stream_is_not_cut() -> None:
    buffer = _buffer(horizon=3)
    _add_episode(buffer, 0.0, 6)
    assert buffer.dones[:6, 0].sum() == 0
    _, _, _, _, _, valid = buffer._online_chunks(np.array([1]), np.array([0]))
    np.testing.assert_array_equal(valid[0], [1, 1, 1])


def test_second_learn_call_ends_the_stored_episode() -> None:
    model = QCFQL(
        "MlpPolicy", PointEnv(), dataset=make_dataset(2), horizon=5, offline_steps=2, batch_size=8,
        policy_kwargs=dict(net_arch=[8]), seed=0,
    )  # fmt: skip
    model.learn(3)
    assert model.replay_buffer.dones[2, 0] == 0
    model.learn(4)  # reset_num_timesteps=True: the env is reset
    buffer = model.replay_buffer
    assert buffer.pos == 7 and buffer.dones[2, 0] == 1 and buffer.timeouts[2, 0] == 1
    _, _, _, _, _, valid = buffer._online_chunks(np.array([1]), np.array([0]))
    np.testing.assert_array_equal(valid[0], [1, 1, 0, 0, 0])


def test_buffer_sampling_is_seeded() -> None:
    data = _episodes_dataset([20, 20])
    first, second = _buffer(horizon=3), _buffer(horizon=3)
    for buffer in (first, second):
        buffer.prefill(data)
        buffer.seed(7)
    assert th.equal(first.sample(32).observations, second.sample(32).observations)
    with pytest.raises(ValueError, match="VecNormalize"):
        first.sample(4, env=object())  # type: ignore[arg-type]


def test_offline_chunks_on_device_match_the_host_path() -> None:
    data = _episodes_dataset([7, 5, 9], success_at={"s": 3})
    host, device = _buffer(horizon=3), _buffer(horizon=3, offline_on_device=True)
    for buffer in (host, device):
        buffer.prefill(data)
        buffer.seed(3)
    starts = np.arange(len(data))
    expected = [th.as_tensor(a) for a in host._offline_chunks(starts)]
    observations, actions, next_obs, rewards, masks, valid = device._build_device_chunks()
    rows = np.minimum(starts[:, None] + np.arange(3), len(data) - 1)
    got = [observations, actions[rows], next_obs, rewards, masks, valid]
    for a, b in zip(got, expected):
        th.testing.assert_close(a, b)
    batch = device.sample(16, source="offline")
    assert batch.actions.shape == (16, 3, 2) and batch.valid.shape == (16, 3)
    again = _buffer(horizon=3, offline_on_device=True)
    again.prefill(data)
    again.seed(3)
    assert th.equal(again.sample(16, source="offline").observations, batch.observations)  # seeded on the device


def test_device_sampler_survives_pickling_and_model_resume(tmp_path) -> None:
    import pickle

    from helpers import make_model

    import sb3_cfp

    buffer = _buffer(horizon=2, offline_on_device=True)
    buffer.prefill(_episodes_dataset([6, 6]))
    buffer.seed(1)
    buffer.sample(4, source="offline")
    clone = pickle.loads(pickle.dumps(buffer))
    assert th.equal(clone.sample(8, source="offline").observations, buffer.sample(8, source="offline").observations)
    model = make_model("qcfql_cfp", offline_steps=8, replay_buffer_kwargs=dict(offline_on_device=True))
    model.pretrain_bc(steps=4)
    model.save(tmp_path / "m.zip")
    model.learn(3)
    resumed = sb3_cfp.load(tmp_path / "m.zip", env=PointEnv(), dataset=make_dataset(4))
    resumed.learn(3)
    for a, b in zip(model.policy.state_dict().values(), resumed.policy.state_dict().values()):
        assert th.equal(a, b)
