"""The critic-mismatch metrics during online fine-tuning, read from the online ring of the replay buffer.

:class:`CriticMismatchCallback` watches the rows the online phase appends to
:class:`~sb3_cfp.common.buffers.ChunkReplayBuffer` (``observations``, ``actions``, ``rewards``, ``dones``,
``timeouts``, one column per env). When an episode completes it scores the episode's chunk-start pairs with the
critic and target critic *as they are then*, so each episode is compared with the critic of roughly the policy
that collected it (the critic keeps training during the episode; with UTD 1 the first pairs of a T-step episode
are scored by a critic T updates newer than the one that acted). Every ``log_freq`` env steps, up to ``max_steps``,
it logs the metrics of :mod:`sb3_cfp.diagnostics.core` over the last ``window_episodes`` completed episodes:

``diagnostics/critic_bias``, ``critic_rmse``, ``critic_spearman`` and ``diagnostics/target_bias``, ``target_rmse``,
``target_spearman``, each with ``_low`` / ``_high`` CI bounds, plus ``diagnostics/episodes`` and ``pairs``.
:attr:`CriticMismatchCallback.history` keeps every logged table.

Only episodes that start after the callback started are used: if ``learn()`` continues without resetting the env
(``reset_num_timesteps=False``), the episode in progress at the start is skipped. Between two rollout ends the
buffer must not wrap around (``train_freq`` much smaller than ``buffer_size``, as always in practice).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_cfp.diagnostics.core import (
    Episode,
    EpisodeInfo,
    MetricTable,
    bootstrap_metrics,
    build_pairs,
    infer_time_limit,
    min_remaining_steps,
    pair_starts,
)
from sb3_cfp.diagnostics.mismatch import CRITIC, TARGET, check_has_critic, ensemble_values, env_time_limit


@dataclasses.dataclass
class _ScoredEpisode:
    """Every complete chunk of one episode, scored when it completed (the truncation rule is applied later)."""

    length: int
    terminated: bool
    truncated: bool
    time: np.ndarray
    returns: np.ndarray
    critic: np.ndarray
    target: np.ndarray
    timesteps: int


class CriticMismatchCallback(BaseCallback):
    """Log the critic's bias, RMSE and Spearman against Monte-Carlo returns of completed online episodes.

    :param log_freq: log every this many env steps (counted in ``model.num_timesteps``)
    :param max_steps: stop after this many env steps of the run (the diagnostic is for the start of fine-tuning)
    :param window_episodes: metrics over the last this many completed episodes
    :param tail_tol: truncation rule (see :func:`sb3_cfp.diagnostics.core.min_remaining_steps`)
    :param min_remaining: the rule in steps (overrides ``tail_tol``)
    :param time_limit: the env's time limit (default: the training env's spec, else the longest truncated episode)
    :param n_bootstrap: episode resamples of the CIs
    :param confidence: CI level
    :param seed: seed of the bootstrap
    :param verbose: 1 prints a line per log
    """

    def __init__(
        self,
        log_freq: int = 5_000,
        max_steps: int = 100_000,
        window_episodes: int = 20,
        tail_tol: float = 0.05,
        min_remaining: int | None = None,
        time_limit: int | None = None,
        n_bootstrap: int = 200,
        confidence: float = 0.95,
        seed: int | None = 0,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        for name, value, low in (
            ("log_freq", log_freq, 1),
            ("max_steps", max_steps, 1),
            ("window_episodes", window_episodes, 1),
        ):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
        if not 0.0 < tail_tol <= 1.0:
            raise ValueError(f"tail_tol must lie in (0, 1], got {tail_tol}")
        if min_remaining is not None and min_remaining < 0:
            raise ValueError(f"min_remaining must be >= 0, got {min_remaining}")
        self.log_freq = int(log_freq)
        self.max_steps = int(max_steps)
        self.window_episodes = int(window_episodes)
        self.tail_tol = tail_tol
        self.min_remaining = min_remaining
        self.time_limit = time_limit
        self.n_bootstrap = n_bootstrap
        self.confidence = confidence
        self.rng = np.random.default_rng(seed)
        self.episodes: list[_ScoredEpisode] = []
        self.history: list[dict[str, Any]] = []
        self._min_rem = 0
        self._limit: int | None = None
        self._start_timesteps = 0
        self._last_timesteps = 0
        self._next_log = 0
        self._ep_start: list[int | None] = []
        self._active = False

    # ------------------------------------------------------------------ SB3 hooks
    def _on_training_start(self) -> None:
        check_has_critic(self.model)
        buffer = self.model.replay_buffer
        gamma = float(self.model.gamma)
        self._min_rem = (
            int(self.min_remaining) if self.min_remaining is not None else min_remaining_steps(gamma, self.tail_tol)
        )
        self._limit = self.time_limit if self.time_limit is not None else env_time_limit(self.training_env)
        self._start_timesteps = self._last_timesteps = int(self.model.num_timesteps)
        self._next_log = self._start_timesteps + self.log_freq
        # A fresh run (num_timesteps reset) starts every env at an episode start; otherwise wait for the first done.
        fresh = self.model.num_timesteps == 0
        start_row = int(buffer.pos)  # absolute rows are counted from here; ring row = (start_row + k) % size
        self._start_row = start_row
        self._ep_start = [0 if fresh else None for _ in range(buffer.n_envs)]
        self._active = True

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        if not self._active:
            return
        self._scan()
        done = self.model.num_timesteps - self._start_timesteps >= self.max_steps
        if self.model.num_timesteps >= self._next_log or done:
            self._log()
            while self._next_log <= self.model.num_timesteps:
                self._next_log += self.log_freq
        if done:
            self._active = False

    # ------------------------------------------------------------------ buffer reading
    def _scan(self) -> None:
        """Find the episodes completed in the rows written since the last scan and score them."""
        buffer = self.model.replay_buffer
        n_envs = buffer.n_envs
        first = (self._last_timesteps - self._start_timesteps) // n_envs
        last = (self.model.num_timesteps - self._start_timesteps) // n_envs  # absolute rows [first, last)
        self._last_timesteps = int(self.model.num_timesteps)
        if last <= first:
            return
        if last - first > buffer.buffer_size:
            raise RuntimeError("the replay buffer wrapped around between two rollout ends; lower train_freq")
        absolute = np.arange(first, last)
        rows = (self._start_row + absolute) % buffer.buffer_size
        done_rows, done_envs = np.nonzero(buffer.dones[rows] > 0.5)
        for k, j in sorted(zip(done_rows.tolist(), done_envs.tolist())):
            end = int(absolute[k])
            start = self._ep_start[j]
            self._ep_start[j] = end + 1
            if start is None or end + 1 - start > buffer.buffer_size:
                continue
            self.episodes.append(self._score(self._read_episode(start, end, j)))
        if len(self.episodes) > self.window_episodes:
            self.episodes = self.episodes[-self.window_episodes :]

    def _read_episode(self, start: int, end: int, env: int) -> Episode:
        buffer = self.model.replay_buffer
        rows = (self._start_row + np.arange(start, end + 1)) % buffer.buffer_size
        truncated = bool(buffer.timeouts[rows[-1], env] > 0.5) if buffer.handle_timeout_termination else False
        return Episode(
            observations=np.asarray(buffer.observations[rows, env], np.float32).reshape(len(rows), -1),
            actions=np.asarray(buffer.actions[rows, env], np.float32).reshape(len(rows), -1),
            rewards=np.asarray(buffer.rewards[rows, env], np.float64),
            terminated=not truncated,
            truncated=truncated,
        )

    def _score(self, episode: Episode) -> _ScoredEpisode:
        model = self.model
        pairs = build_pairs([episode], int(model.horizon), float(model.gamma), 0, None)
        values = {}
        with th.no_grad():
            for name, critic in ((CRITIC, model.policy.critic), (TARGET, model.policy.critic_target)):
                members = th.as_tensor(ensemble_values(critic, pairs, model.device))
                values[name] = (members.mean(0) if model.q_agg == "mean" else members.min(0).values).numpy()
        return _ScoredEpisode(
            length=episode.info.length,
            terminated=episode.terminated,
            truncated=episode.truncated,
            time=pairs.time,
            returns=pairs.returns,
            critic=values[CRITIC],
            target=values[TARGET],
            timesteps=int(model.num_timesteps),
        )

    # ------------------------------------------------------------------ metrics
    def current_table(self) -> MetricTable | None:
        """Metrics over the episodes of the window (None if no usable pair yet)."""
        if not self.episodes:
            return None
        limit = infer_time_limit([EpisodeInfo(e.length, e.terminated, e.truncated) for e in self.episodes], self._limit)
        q, t, g, ep = [], [], [], []
        for i, e in enumerate(self.episodes):
            keep_starts = pair_starts(
                e.length, int(self.model.horizon), e.length if e.truncated else limit, self._min_rem
            )
            keep = np.isin(e.time, keep_starts)
            q.append(np.stack([e.critic[keep], e.target[keep]]))
            g.append(e.returns[keep])
            t.append(e.time[keep])
            ep.append(np.full(int(keep.sum()), i))
        returns = np.concatenate(g)
        if returns.size == 0:
            return None
        values = np.concatenate(q, axis=1)
        return bootstrap_metrics(
            {CRITIC: values[0], TARGET: values[1]},
            returns,
            np.concatenate(ep),
            n_bootstrap=self.n_bootstrap,
            confidence=self.confidence,
            rng=self.rng,
        )

    def _log(self) -> None:
        table = self.current_table()
        if table is None:
            return
        for name, prefix in ((CRITIC, "critic"), (TARGET, "target")):
            for metric in ("bias", "rmse", "spearman"):
                est = table.estimates[name][metric]
                self.logger.record(f"diagnostics/{prefix}_{metric}", est.value)
                self.logger.record(f"diagnostics/{prefix}_{metric}_low", est.low)
                self.logger.record(f"diagnostics/{prefix}_{metric}_high", est.high)
        self.logger.record("diagnostics/episodes", table.n_episodes)
        self.logger.record("diagnostics/pairs", table.n_pairs)
        self.history.append({"timesteps": int(self.model.num_timesteps), **table.to_dict()})
        if self.verbose >= 1:
            bias = table.estimates[CRITIC]["bias"]
            print(
                f"[critic mismatch] step {self.model.num_timesteps}: bias {bias.value:.4g} "
                f"[{bias.low:.3g}, {bias.high:.3g}] over {table.n_episodes} episodes"
            )
