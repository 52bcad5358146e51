"""Small gymnasium wrappers shared by the env factories."""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium


class IsSuccessWrapper(gymnasium.Wrapper):
    """Copy ``info["success"]`` to ``info["is_success"]`` on every step.

    SB3's ``EvalCallback`` (and ``Monitor``'s ``info_keywords``) read ``is_success`` from the final step's info to
    report a success rate; OGBench and Robomimic envs report ``success``.

    :param env: an env whose step info holds ``"success"``
    """

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if "success" not in info:
            raise KeyError(f"IsSuccessWrapper: the wrapped env's step info has no 'success' key (keys: {sorted(info)})")
        info["is_success"] = bool(info["success"])
        return obs, reward, terminated, truncated, info


class SparseRewardWrapper(gymnasium.Wrapper):
    """The sparse-reward transform of the CFP paper (Scene) and QC's ``--sparse``: 0 on full success, else -1.

    The wrapped env must use the OGBench singletask convention ``r = -(number of unsolved sub-tasks) <= 0``, so
    ``r == 0`` exactly when everything is solved. The dense reward is kept in ``info["dense_reward"]``.

    :param env: an env with non-positive rewards
    """

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["dense_reward"] = float(reward)
        return obs, sparse_reward(float(reward)), terminated, truncated, info


def sparse_reward(reward: float) -> float:
    """0.0 if ``reward == 0`` else -1.0 (the same transform as :func:`sb3_cfp.datasets.core.sparsify_rewards`).

    :param reward: a dense reward ``<= 0``
    :raises ValueError: for a positive reward (not the OGBench singletask convention)
    """
    if reward > 0:
        raise ValueError(f"sparse reward transform expects rewards <= 0 (OGBench singletask), got {reward}")
    return 0.0 if reward == 0 else -1.0
