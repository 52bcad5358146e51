"""Open-loop execution of action chunks: one queue of pending actions per env (as ``ColinQiyangLi/qc@main.py``).

A chunk of h actions is sampled when an env's queue is empty, one action is popped per env step, and the queue is
cleared at every episode start, so a chunk cut by an episode end is discarded. The queue state is a plain
:class:`ActionQueue` (numpy only) that travels through SB3's ``predict(obs, state, episode_start)``, which makes
``evaluate_policy``, ``EvalCallback`` and RL Zoo's ``enjoy`` work unchanged, and pickles with the model.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class ActionQueue:
    """Pending actions of each env.

    :param actions: (n_envs, h, A) the current chunk of each env
    :param cursor: (n_envs,) index of the next action to pop; ``cursor == h`` means empty
    """

    actions: np.ndarray
    cursor: np.ndarray

    @classmethod
    def empty(cls, n_envs: int, horizon: int, action_dim: int) -> ActionQueue:
        return cls(
            np.zeros((n_envs, horizon, action_dim), dtype=np.float32),
            np.full((n_envs,), horizon, dtype=np.int64),
        )

    @property
    def horizon(self) -> int:
        return int(self.actions.shape[1])

    @property
    def n_envs(self) -> int:
        return int(self.actions.shape[0])

    def copy(self) -> ActionQueue:
        return ActionQueue(self.actions.copy(), self.cursor.copy())

    def needs_chunk(self) -> np.ndarray:
        """Boolean (n_envs,) mask of the envs whose queue is empty."""
        return self.cursor >= self.horizon

    def reset(self, episode_start: np.ndarray | None) -> None:
        """Empty the queues of the envs where a new episode starts.

        :param episode_start: (n_envs,) booleans, or None for no reset
        """
        if episode_start is not None:
            self.cursor[np.asarray(episode_start, dtype=bool).reshape(-1)] = self.horizon

    def push(self, env_mask: np.ndarray, chunks: np.ndarray) -> None:
        """Load new chunks into the envs selected by ``env_mask``.

        :param env_mask: (n_envs,) booleans
        :param chunks: (env_mask.sum(), h, A)
        """
        self.actions[env_mask] = chunks
        self.cursor[env_mask] = 0

    def pop(self) -> np.ndarray:
        """Pop one action per env; every queue must be non-empty. :return: (n_envs, A)"""
        if np.any(self.needs_chunk()):
            raise RuntimeError("pop() on an empty action queue; push a chunk first")
        actions = self.actions[np.arange(self.n_envs), self.cursor].copy()
        self.cursor += 1
        return actions
