"""The replay buffer: offline data kept beside an online ring, sampled as contiguous action chunks.

Layout (sampling semantics as ``ColinQiyangLi/qc@utils/datasets.py``, ``sample_sequence``):

- the **online ring** is SB3's :class:`~stable_baselines3.common.buffers.ReplayBuffer` storage, shape
  ``(buffer_size, n_envs, ...)``; each env column is its own contiguous stream. ``dones`` marks episode ends
  (termination or truncation) and ``timeouts`` truncations, as in SB3; the bootstrap mask is
  ``1 - dones * (1 - timeouts)``.
- the **offline segment** holds an :class:`~sb3_cfp.datasets.core.OfflineDataset` as flat arrays with separate
  ``terminals`` (trajectory ends) and ``masks`` (bootstrap), prefilled by vectorised assignment. Online data never
  overwrite it (the paper's ``B <- D``, then append).

``sample`` draws chunk start indices uniformly over every stored transition (offline and online alike, or a
fixed ``offline_ratio``) and returns, for chunk length h (1 for FQL):

- ``rewards`` = sum_{i<h} gamma^i r_{t+i}, ``masks`` = min_{i<h} mask_{t+i} (the h-step bootstrap mask),
- ``valid[:, i]`` = 1 if no episode end happened strictly before step i (the terminal step itself is valid),
- ``next_observations`` = s_{t+h}, i.e. ``next_obs`` of the chunk's last step.

Chunks never read past the newest online transition: it acts as an episode end for ``valid``. And a transition
whose ``next_obs`` is not the observation stored after it in the same env column (an env reset without an episode
end, e.g. a second ``learn()`` call, or a resumed run) is marked as a time-limit truncation when the next
transition arrives, so no chunk ever joins two episodes.

Index sampling uses the buffer's own ``numpy.random.Generator`` (:meth:`ChunkReplayBuffer.seed`), saved with the
buffer and with model checkpoints, so a resumed run draws the same batches as an uninterrupted one.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_cfp.common.checks import check_count, check_offline_ratio, check_real


class ChunkSamples(NamedTuple):
    """A batch of action chunks.

    :param observations: s_t, (B, obs_dim)
    :param actions: a_{t:t+h}, (B, h, A), scaled to [-1, 1]
    :param next_observations: s_{t+h}, (B, obs_dim)
    :param rewards: h-step discounted reward sum, (B,)
    :param masks: h-step bootstrap mask (min over the chunk), (B,)
    :param valid: per-step validity, (B, h); ``valid[:, -1]`` weighs the critic loss
    """

    observations: th.Tensor
    actions: th.Tensor
    next_observations: th.Tensor
    rewards: th.Tensor
    masks: th.Tensor
    valid: th.Tensor


def chunk_statistics(
    rewards: np.ndarray, masks: np.ndarray, terminals: np.ndarray, gamma: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Running chunk quantities of the reference sequence sampler, vectorised over the batch.

    :param rewards: (B, h) per-step rewards
    :param masks: (B, h) per-step bootstrap masks
    :param terminals: (B, h) per-step episode-end flags
    :param gamma: discount
    :return: ``(discounted_reward_sums, cumulative_masks, valid)``, each (B, h): entry i covers steps 0..i
    """
    horizon = rewards.shape[1]
    discounts = gamma ** np.arange(horizon, dtype=np.float64)
    reward_sums = np.cumsum(rewards.astype(np.float64) * discounts, axis=1)
    cum_masks = np.minimum.accumulate(masks, axis=1)
    cum_terminals = np.maximum.accumulate(terminals, axis=1)
    valid = np.ones_like(cum_terminals, dtype=np.float32)
    valid[:, 1:] = 1.0 - cum_terminals[:, :-1]
    return reward_sums.astype(np.float32), cum_masks.astype(np.float32), valid


class ChunkReplayBuffer(ReplayBuffer):
    """SB3 replay buffer that keeps an offline dataset and samples contiguous action chunks.

    :param buffer_size: capacity of the online ring (in transitions, over all envs)
    :param observation_space: observation space (flat Box)
    :param action_space: action space (Box); stored actions are scaled to [-1, 1]
    :param device: torch device of the samples
    :param n_envs: number of parallel envs
    :param optimize_memory_usage: not supported (it breaks chunk contiguity at episode ends)
    :param handle_timeout_termination: keep truncation apart from termination (SB3 semantics)
    :param horizon: chunk length h (1 for FQL)
    :param gamma: discount for the in-chunk reward sum
    :param offline_ratio: if set, the fraction of each batch drawn from the offline data (RLPD-style mixing)
        once online data exist; None samples uniformly over all stored transitions (the references' default)
    :param check_continuity: mark a stored transition as truncated when the next one added to its env column does
        not start from its ``next_obs`` (see the module docstring)
    :param offline_on_device: keep the offline chunks on the training device (computed once at prefill) and draw
        their indices there: offline and warm-up batches then need no host work and no host-to-device copy (for
        GPUs and graph-captured updates; it costs the chunk tensors' memory on the device)
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        horizon: int = 1,
        gamma: float = 0.99,
        offline_ratio: float | None = None,
        check_continuity: bool = True,
        offline_on_device: bool = False,
    ) -> None:
        if optimize_memory_usage:
            raise ValueError("ChunkReplayBuffer does not support optimize_memory_usage=True")
        if not isinstance(observation_space, spaces.Box) or not isinstance(action_space, spaces.Box):
            raise TypeError("ChunkReplayBuffer needs Box observation and action spaces (flatten Dict observations)")
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=False,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.horizon = check_count("horizon", horizon, 1)
        self.gamma = check_real("gamma", gamma, 0.0, 1.0)
        self.offline_ratio = check_offline_ratio(offline_ratio)
        self.check_continuity = bool(check_continuity)
        self.offline_on_device = bool(offline_on_device)
        self.rng = np.random.default_rng()
        self.device_rng: th.Generator | None = th.Generator(device=self.device) if self.offline_on_device else None
        self._device_chunks: tuple[th.Tensor, ...] | None = None
        self._chunk_tables: tuple[np.ndarray, ...] | None = None
        obs_dim = int(np.prod(self.obs_shape))
        self.offline_observations = np.zeros((0, obs_dim), dtype=np.float32)
        self.clear_offline()

    # ------------------------------------------------------------------ sizes
    @property
    def offline_size(self) -> int:
        """Number of offline transitions held."""
        return int(self.offline_rewards.shape[0])

    def online_rows(self) -> int:
        """Number of filled rows of the online ring (each row holds one transition per env)."""
        return self.buffer_size if self.full else self.pos

    def size(self) -> int:
        """Total number of stored transitions (offline + online over all envs)."""
        return self.offline_size + self.online_rows() * self.n_envs

    def seed(self, seed: int | None) -> None:
        """Re-seed the index sampler.

        :param seed: seed of the buffer's ``numpy.random.Generator`` (None: fresh entropy)
        """
        self.rng = np.random.default_rng(seed)
        if self.device_rng is not None:
            self.device_rng.manual_seed(int(self.rng.integers(2**62)) if seed is None else int(seed))

    # ------------------------------------------------------------------ filling
    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """SB3's ``add``, after ending the previous transition of every env column whose ``next_obs`` is not ``obs``.

        :param obs: (n_envs, obs_dim) s_t
        :param next_obs: (n_envs, obs_dim) s_{t+1}
        :param action: (n_envs, A) a_t, scaled to [-1, 1]
        :param reward: (n_envs,) r_t
        :param done: (n_envs,) episode ends (termination or truncation)
        :param infos: per-env info dicts (``TimeLimit.truncated``)
        """
        if self.check_continuity and (self.pos > 0 or self.full):
            prev = (self.pos - 1) % self.buffer_size
            stored = self.next_observations[prev].reshape(self.n_envs, -1)
            jumped = np.any(stored != np.asarray(obs, dtype=stored.dtype).reshape(self.n_envs, -1), axis=1)
            self._end_episodes(prev, jumped & (self.dones[prev] == 0))
        super().add(obs, next_obs, action, reward, done, infos)

    def _end_episodes(self, row: int, envs: np.ndarray) -> None:
        """Mark ``row`` of the selected env columns as a time-limit truncation (episode end, bootstrap kept)."""
        self.dones[row, envs] = 1.0
        if self.handle_timeout_termination:
            self.timeouts[row, envs] = 1.0

    def close_open_episodes(self) -> bool:
        """Mark the newest online transition of each env as a truncation if it ends no episode already.

        For a run that resets its envs without storing an episode end (a resumed run, ``learn()`` again); the next
        :meth:`add` would also detect it. Truncation keeps bootstrapping from it (mask 1) while ending chunks there.

        :return: whether a transition was marked
        """
        if self.pos == 0 and not self.full:
            return False
        newest = (self.pos - 1) % self.buffer_size
        open_episode = self.dones[newest] == 0
        self._end_episodes(newest, open_episode)
        return bool(open_episode.any())

    def prefill(self, dataset: Any) -> None:
        """Store an offline dataset (an :class:`~sb3_cfp.datasets.core.OfflineDataset`) by vectorised assignment.

        Actions are scaled from the action space bounds to [-1, 1] (identity for ``Box(-1, 1)``); the last row is
        forced to be an episode end so that no chunk runs past the offline data. Replaces earlier offline data.

        :param dataset: object with ``observations, actions, rewards, next_observations, terminals, masks``
        """
        obs_dim = self.offline_observations.shape[1]
        if dataset.observations.shape[1:] != (obs_dim,):
            raise ValueError(
                f"offline observations have shape {dataset.observations.shape[1:]}, the buffer expects ({obs_dim},)"
            )
        if dataset.actions.shape[1:] != (self.action_dim,):
            raise ValueError(
                f"offline actions have shape {dataset.actions.shape[1:]}, the buffer expects ({self.action_dim},)"
            )
        low, high = self.action_space.low, self.action_space.high
        # np.asarray: no copy for float32 inputs (a 100M-transition dataset must not be held twice)
        self.offline_observations = np.asarray(dataset.observations, dtype=np.float32)
        self.offline_next_observations = np.asarray(dataset.next_observations, dtype=np.float32)
        if np.all(low == -1.0) and np.all(high == 1.0):
            self.offline_actions = np.asarray(dataset.actions, dtype=np.float32)
        else:
            self.offline_actions = (2.0 * (dataset.actions - low) / (high - low) - 1.0).astype(np.float32)
        self.offline_rewards = np.asarray(dataset.rewards, dtype=np.float32).reshape(-1)
        self.offline_terminals = np.asarray(dataset.terminals, dtype=np.float32).reshape(-1)
        self.offline_masks = np.asarray(dataset.masks, dtype=np.float32).reshape(-1)
        if self.offline_size and self.offline_terminals[-1] != 1.0:
            self.offline_terminals = self.offline_terminals.copy()
            self.offline_terminals[-1] = 1.0
        self._device_chunks = self._chunk_tables = None

    def clear_offline(self) -> None:
        """Drop the offline data (e.g. before loading the next shard of a sharded dataset)."""
        obs_dim, act_dim = self.offline_observations.shape[1], self.action_dim
        self.offline_observations = np.zeros((0, obs_dim), dtype=np.float32)
        self.offline_next_observations = np.zeros((0, obs_dim), dtype=np.float32)
        self.offline_actions = np.zeros((0, act_dim), dtype=np.float32)
        for field in ("offline_rewards", "offline_terminals", "offline_masks"):
            setattr(self, field, np.zeros((0,), dtype=np.float32))
        self._device_chunks = self._chunk_tables = None

    def online_masks(self, rows: Any = slice(None), envs: Any = slice(None)) -> np.ndarray:
        """Bootstrap masks of the online ring: 0 on true terminations, 1 otherwise (truncation bootstraps).

        :param rows: row index (array) to read; all rows by default
        :param envs: env index (array) to read, broadcast with ``rows``; all envs by default
        """
        dones = self.dones[rows, envs]
        if not self.handle_timeout_termination:
            return 1.0 - dones
        return 1.0 - dones * (1.0 - self.timeouts[rows, envs])

    # ------------------------------------------------------------------ sampling
    def sample(  # type: ignore[override]
        self, batch_size: int, env: VecNormalize | None = None, source: str = "all"
    ) -> ChunkSamples:
        """Sample ``batch_size`` chunks of length :attr:`horizon`.

        :param batch_size: number of chunks B
        :param env: must be None: VecNormalize is not supported (the offline data fix the input scale)
        :param source: 'all' (offline + online, see ``offline_ratio``), 'offline' or 'online'
        :raises ValueError: when ``env`` is given
        """
        if env is not None:
            raise ValueError("ChunkReplayBuffer does not normalise observations: VecNormalize is not supported")
        num_offline, num_online = self._split_batch(batch_size, source)
        if self.offline_on_device and num_offline:
            offline = self._offline_chunks_on_device(num_offline)
            if not num_online:
                return offline
            online = self.sample(num_online, source="online")
            return ChunkSamples(*(th.cat(pair, dim=0) for pair in zip(offline, online)))
        parts = []
        if num_offline:
            parts.append(self._offline_chunks(self.rng.integers(0, self.offline_size, size=num_offline)))
        if num_online:
            starts = self.rng.integers(0, self.online_rows() * self.n_envs, size=num_online)
            parts.append(self._online_chunks(starts // self.n_envs, starts % self.n_envs))
        arrays = parts[0] if len(parts) == 1 else tuple(np.concatenate(x, axis=0) for x in zip(*parts))
        # as_tensor: every array here is a fresh gather, so on a CPU the batch can share its memory (no copy)
        return ChunkSamples(*(th.as_tensor(a, device=self.device) for a in arrays))

    def _split_batch(self, batch_size: int, source: str) -> tuple[int, int]:
        n_off, n_on = self.offline_size, self.online_rows() * self.n_envs
        if source == "offline":
            if n_off == 0:
                raise RuntimeError("the replay buffer holds no offline data to sample from")
            return batch_size, 0
        if source == "online":
            if n_on == 0:
                raise RuntimeError("the replay buffer holds no online data to sample from")
            return 0, batch_size
        if source != "all":
            raise ValueError(f"source must be 'all', 'offline' or 'online', got {source!r}")
        if n_off + n_on == 0:
            raise RuntimeError("the replay buffer is empty")
        if self.offline_ratio is not None and n_off and n_on:
            num_offline = int(round(self.offline_ratio * batch_size))
        else:
            num_offline = int(self.rng.binomial(batch_size, n_off / (n_off + n_on)))
        return num_offline, batch_size - num_offline

    def _offline_chunks_on_device(self, batch_size: int) -> ChunkSamples:
        """``batch_size`` offline chunks drawn and gathered on the device (see ``offline_on_device``)."""
        if self._device_chunks is None:
            self._device_chunks = self._build_device_chunks()
        observations, actions, next_observations, rewards, masks, valid = self._device_chunks
        n = self.offline_size
        starts = th.randint(0, n, (batch_size,), device=self.device, generator=self.device_rng)
        rows = th.clamp(starts[:, None] + th.arange(self.horizon, device=self.device), max=n - 1)
        return ChunkSamples(
            observations[starts],
            actions[rows],
            next_observations[starts],
            rewards[starts],
            masks[starts],
            valid[starts],
        )

    def _offline_chunk_tables(self, block: int = 65_536) -> tuple[np.ndarray, ...]:
        """Every offline chunk's last row and statistics, computed once with :func:`chunk_statistics` (row by row
        the same numbers as computing them per batch), so that an offline batch is gathers only.

        :return: ``(last_rows, discounted_reward_sums, cumulative_masks, valid)``: (n,), (n,), (n,), (n, h)
        """
        if self._chunk_tables is None:
            n, h = self.offline_size, self.horizon
            reward_sums, masks = np.empty(n, np.float32), np.empty(n, np.float32)
            valid = np.empty((n, h), np.float32)
            for low in range(0, n, block):
                starts = np.arange(low, min(low + block, n))
                rows = np.minimum(starts[:, None] + np.arange(h), n - 1)
                r, m, v = chunk_statistics(
                    self.offline_rewards[rows], self.offline_masks[rows], self.offline_terminals[rows], self.gamma
                )
                reward_sums[starts], masks[starts], valid[starts] = r[:, -1], m[:, -1], v
            self._chunk_tables = (np.minimum(np.arange(n) + h - 1, n - 1), reward_sums, masks, valid)
        return self._chunk_tables

    def _build_device_chunks(self) -> tuple[th.Tensor, ...]:
        """Every offline chunk's observations and statistics (:meth:`_offline_chunk_tables`) as device tensors."""
        last_rows, reward_sums, masks, valid = self._offline_chunk_tables()
        arrays = (
            self.offline_observations,
            self.offline_actions,
            self.offline_next_observations[last_rows],
            reward_sums,
            masks,
            valid,
        )
        return tuple(th.as_tensor(np.ascontiguousarray(a), device=self.device) for a in arrays)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_device_chunks"] = state["_chunk_tables"] = None  # derived from the offline arrays; rebuilt on demand
        generator = state.pop("device_rng", None)
        state["_device_rng_state"] = None if generator is None else generator.get_state()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        generator_state = state.pop("_device_rng_state", None)
        self.__dict__.update(state)
        self._chunk_tables = None  # absent from buffers pickled before the tables existed
        self.device_rng = None
        if getattr(self, "offline_on_device", False):
            self.device_rng = th.Generator(device=self.device)
            if generator_state is not None:
                self.device_rng.set_state(generator_state)

    def _offline_chunks(self, starts: np.ndarray) -> tuple[np.ndarray, ...]:
        last_rows, reward_sums, masks, valid = self._offline_chunk_tables()
        rows = np.minimum(starts[:, None] + np.arange(self.horizon), self.offline_size - 1)
        return (
            self.offline_observations[starts],
            self.offline_actions[rows],
            self.offline_next_observations[last_rows[starts]],
            reward_sums[starts],
            masks[starts],
            valid[starts],
        )

    def _online_chunks(self, start_rows: np.ndarray, env_ids: np.ndarray) -> tuple[np.ndarray, ...]:
        newest = (self.pos - 1) % self.buffer_size
        offsets = np.arange(self.horizon)
        if self.full:
            rows = (start_rows[:, None] + offsets) % self.buffer_size
        else:
            rows = np.minimum(start_rows[:, None] + offsets, newest)
        envs = env_ids[:, None]
        terminals = np.maximum(self.dones[rows, envs], (rows == newest).astype(np.float32))
        obs = self.observations[start_rows, env_ids].reshape(len(start_rows), -1)
        next_obs = self.next_observations[rows[:, -1], env_ids].reshape(len(start_rows), -1)
        return self._assemble(
            obs.astype(np.float32),
            self.actions[rows, envs].astype(np.float32),
            next_obs.astype(np.float32),
            self.rewards[rows, envs],
            self.online_masks(rows, envs),
            terminals,
        )

    def _assemble(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        next_obs: np.ndarray,
        rewards: np.ndarray,
        masks: np.ndarray,
        terminals: np.ndarray,
    ) -> tuple[np.ndarray, ...]:
        reward_sums, cum_masks, valid = chunk_statistics(rewards, masks, terminals, self.gamma)
        return obs, actions, next_obs, reward_sums[:, -1], cum_masks[:, -1], valid
