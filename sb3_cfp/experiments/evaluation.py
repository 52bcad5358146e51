"""The experiments' evaluator: the paper's protocol (:mod:`sb3_cfp.common.evaluation`) on envs kept for a whole run.

Episode ``i`` of an evaluation resets its env with seed ``seed + i`` and draws its policy noise from a generator
seeded ``seed + i`` at every evaluation point of a run (the same start states at every point), so an episode
depends on the policy and its seed only. ``n_envs`` runs episodes side by side (see :mod:`sb3_cfp.common.evaluation`
for what that changes). An evaluation never changes the course of training (it runs inside
:func:`sb3_cfp.common.checkpoints.isolated_rng`).
"""

from __future__ import annotations

from typing import Any

from sb3_cfp.common.evaluation import EvaluationRecord, evaluate_episodes

__all__ = ["Evaluator"]


class Evaluator:
    """Evaluates a model on envs of its own (created on first use, kept until :meth:`close`).

    :param env_id: gymnasium id
    :param env_kwargs: keyword arguments of ``gymnasium.make``
    :param episodes: episodes per evaluation
    :param seed: seed of the first episode (episode ``i`` uses ``seed + i``, for its start state and its noise)
    :param n_envs: envs stepped side by side (1: every episode exactly; more: one policy call for several)
    """

    def __init__(self, env_id: str, env_kwargs: dict[str, Any], episodes: int, seed: int, n_envs: int = 1) -> None:
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs)
        self.episodes = int(episodes)
        self.seed = int(seed)
        self.n_envs = max(1, min(int(n_envs), self.episodes))
        self._envs: list[Any] = []

    def _make_env(self) -> Any:
        import gymnasium as gym

        return gym.make(self.env_id, **self.env_kwargs)

    def evaluate(self, model: Any) -> EvaluationRecord:
        """Run the episodes (:func:`~sb3_cfp.common.evaluation.evaluate_episodes`).

        :param model: an SB3 model with a flow policy
        :return: success rate, mean return and the per-episode values
        """
        while len(self._envs) < self.n_envs:
            self._envs.append(self._make_env())
        return evaluate_episodes(model.policy, self._envs, self.episodes, self.seed)

    def close(self) -> None:
        """Close the envs."""
        for env in self._envs:
            env.close()
        self._envs = []
