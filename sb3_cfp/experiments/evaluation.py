"""The paper's evaluation protocol: the stochastic policy, open-loop chunks, N episodes, the final step's success.

As the references (``ColinQiyangLi/qc@evaluation.py``, ``seohongpark/fql@evaluation.py``): a dedicated
evaluation env, actions sampled with noise (no deterministic mode), chunks executed open loop through
``predict(obs, state, episode_start)``, and per episode the success flag of the **last** step's ``info``
(``info["success"]``, else ``info["is_success"]``), averaged over the episodes.

An evaluation never changes the course of training: it runs inside
:func:`sb3_cfp.common.checkpoints.isolated_rng`, which seeds the generators for the evaluation and restores their
previous states afterwards. Episode ``i`` resets its env with
seed ``seed + i`` at every evaluation point of a run (the same start states at every point).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from sb3_cfp.common.checkpoints import isolated_rng


def episode_success(info: dict[str, Any]) -> bool:
    """The success flag of an episode's last ``info``: ``success``, else ``is_success``, else False.

    :param info: the last step's info
    """
    if "success" in info:
        return bool(info["success"])
    return bool(info.get("is_success", False))


class Evaluator:
    """Evaluates a model on its own env (created once, on first use).

    :param env_id: gymnasium id
    :param env_kwargs: keyword arguments of ``gymnasium.make``
    :param episodes: episodes per evaluation
    :param seed: seed of the first episode (episode ``i`` uses ``seed + i``); also seeds the policy's noise
    """

    def __init__(self, env_id: str, env_kwargs: dict[str, Any], episodes: int, seed: int) -> None:
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs)
        self.episodes = int(episodes)
        self.seed = int(seed)
        self._env: Any = None

    def _make_env(self) -> Any:
        if self._env is None:
            import gymnasium as gym

            self._env = gym.make(self.env_id, **self.env_kwargs)
        return self._env

    def evaluate(self, model: Any) -> dict[str, Any]:
        """Run the episodes; returns success rate, mean return and the per-episode values.

        :param model: an SB3 model with the flow policies' ``predict(obs, state, episode_start)``
        """
        start = time.perf_counter()
        successes, returns, lengths = [], [], []
        with isolated_rng(self.seed):
            env = self._make_env()
            for episode in range(self.episodes):
                obs, info = env.reset(seed=self.seed + episode)
                state, episode_start, done = None, np.array([True]), False
                total, length = 0.0, 0
                while not done:
                    action, state = model.predict(obs[None], state=state, episode_start=episode_start)
                    episode_start = np.array([False])
                    obs, reward, terminated, truncated, info = env.step(action[0])
                    total += float(reward)
                    length += 1
                    done = bool(terminated or truncated)
                successes.append(episode_success(info))
                returns.append(total)
                lengths.append(length)
        return {
            "success_rate": float(np.mean(successes)),
            "return_mean": float(np.mean(returns)),
            "episodes": self.episodes,
            "successes": [int(s) for s in successes],
            "returns": returns,
            "lengths": lengths,
            "wall_s": time.perf_counter() - start,
        }

    def close(self) -> None:
        """Close the env."""
        if self._env is not None:
            self._env.close()
            self._env = None
