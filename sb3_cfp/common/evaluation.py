"""The evaluation protocol: the one loop that runs a flow policy's evaluation episodes, batched over a few envs.

Every evaluation of the package runs here: :class:`~sb3_cfp.common.callbacks.PhaseEvalCallback`, the experiments'
:class:`~sb3_cfp.experiments.evaluation.Evaluator` (its learning curves and offline curves) and the rollouts of the
critic-mismatch diagnostic (:func:`~sb3_cfp.diagnostics.mismatch.rollout`).

The protocol is the references' (``ColinQiyangLi/qc@evaluation.py``, ``seohongpark/fql@evaluation.py``): the
stochastic policy (noise sampled), chunks executed open loop, and per episode the success flag of the **last**
step's ``info`` (:data:`SUCCESS_KEYS`: ``info["success"]``, else ``info["is_success"]``). On top of it, this project
fixes what an episode depends on, so that evaluation points and runs can be compared episode by episode:

- episode ``i`` resets its env with seed ``seed + i`` (the same start states at every evaluation point);
- its policy noise comes from a generator of its own, seeded ``seed + i``, drawn in the order the episode needs it.

So an episode's outcome depends on the policy and ``seed + i`` only: not on the other episodes or their lengths,
nor on the random streams of training, which the evaluation leaves untouched
(:func:`~sb3_cfp.common.checkpoints.isolated_rng`, the package's one isolator of random streams).

Several envs (copies of one env) run that many episodes side by side with one policy call per step for all of
them. It pays where the policy call is the cost (QC's best-of-N); where the simulator step is (FQL on OGBench: about
95% of an evaluation, measured in ``docs/benchmarks.md``) it saves little. A batched matmul rounds differently from
the same rows one at a time (the BLAS kernels block by batch size), so actions differ in the last bits and an
episode can, rarely, end differently; one env gives every episode exactly. The envs step one after another in this
process (the policy call is what batching saves; a run keeps to one core).

An evaluation's result is one :class:`EvaluationRecord` (a JSON-ready dict), whoever runs it.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any, TypedDict

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_cfp.common.checkpoints import isolated_rng
from sb3_cfp.common.checks import check_count
from sb3_cfp.common.chunking import ActionQueue

SUCCESS_KEYS: tuple[str, ...] = ("success", "is_success")
"""The ``info`` keys of an episode's success, in the order they are read (the first one present counts)."""


class EvaluationRecord(TypedDict):
    """The result of one evaluation, as every evaluator of the package returns and saves it.

    ``success_rate`` and ``return_mean`` are over the episodes; ``successes`` (0 / 1), ``returns`` (undiscounted)
    and ``lengths`` (env steps) are per episode, episode ``i`` at index ``i``; ``wall_s`` is the evaluation's wall
    time.
    """

    success_rate: float
    return_mean: float
    episodes: int
    successes: list[int]
    returns: list[float]
    lengths: list[int]
    wall_s: float


@dataclasses.dataclass
class EvaluationEpisode:
    """One episode as the protocol ran it.

    :param seed: its seed (of its start state and of its noise)
    :param episode_return: undiscounted return
    :param length: env steps
    :param success: the success flag of its last ``info`` (:func:`success_flag`; None when the env reports none)
    :param terminated: it ended in a terminal state
    :param truncated: a time limit cut it (and it did not also terminate)
    :param observations: with ``record_steps``: the observation before each step, flattened to float32
    :param actions: with ``record_steps``: each executed action scaled to [-1, 1] (as the replay buffer stores it)
    :param rewards: with ``record_steps``: each step's reward
    """

    seed: int
    episode_return: float = 0.0
    length: int = 0
    success: bool | None = None
    terminated: bool = False
    truncated: bool = False
    observations: list[np.ndarray] | None = None
    actions: list[np.ndarray] | None = None
    rewards: list[float] | None = None


def success_flag(info: dict[str, Any]) -> bool | None:
    """The success flag of an episode's last ``info`` (the first of :data:`SUCCESS_KEYS` present), else None.

    :param info: the last step's info
    """
    for key in SUCCESS_KEYS:
        if key in info:
            return bool(info[key])
    return None


def episode_success(info: dict[str, Any]) -> bool:
    """:func:`success_flag`, with False for an env that reports no success.

    :param info: the last step's info
    """
    return bool(success_flag(info))


def evaluation_envs(env: gym.Env | VecEnv) -> list[gym.Env]:
    """The gymnasium envs the protocol resets (each episode with its own seed) and steps: ``env`` or a
    ``DummyVecEnv``'s envs.

    :param env: a gymnasium env or a ``DummyVecEnv`` of copies of one env
    :raises TypeError: for another VecEnv (a subprocess or wrapped VecEnv resets its envs itself, unseeded) or
        anything that is not an env
    """
    if isinstance(env, DummyVecEnv):
        return list(env.envs)
    if isinstance(env, VecEnv):
        raise TypeError(
            f"the evaluation protocol resets every episode with its own seed, which a {type(env).__name__} does not "
            "allow: pass a gymnasium env or a DummyVecEnv"
        )
    if isinstance(env, gym.Env):
        return [env]
    raise TypeError(f"an evaluation env must be a gymnasium Env or a DummyVecEnv, got {type(env).__name__}")


def _episode_noise(policy: Any, generator: th.Generator) -> th.Tensor:
    """One state's policy noise (:meth:`~sb3_cfp.common.policies.FlowPolicy.target_noise`'s shape without the batch
    dim) from an episode's own generator."""
    return th.randn(policy.noise_shape, generator=generator)


def run_episodes(
    policy: Any,
    envs: Sequence[gym.Env],
    episodes: int,
    seed: int,
    deterministic: bool = False,
    record_steps: bool = False,
) -> list[EvaluationEpisode]:
    """Run ``episodes`` episodes of ``policy`` with the protocol of the module docstring.

    :param policy: a :class:`~sb3_cfp.common.policies.FlowPolicy`
    :param envs: copies of one env, stepped side by side (the first ``min(len(envs), episodes)``); not closed here
    :param episodes: number of episodes
    :param seed: seed of episode 0 (episode ``i``: ``seed + i``, for its start state and its noise)
    :param deterministic: the deterministic policy instead of the paper's stochastic one (no noise drawn)
    :param record_steps: also keep each episode's observations, executed (scaled) actions and rewards
    :return: the episodes, episode ``i`` at index ``i``
    """
    episodes = check_count("episodes", episodes, 1)
    if len(envs) == 0:
        raise ValueError("at least one evaluation env is needed, none was given")
    slots = min(len(envs), episodes)
    envs = list(envs[:slots])
    results = [
        EvaluationEpisode(seed + i, **({"observations": [], "actions": [], "rewards": []} if record_steps else {}))
        for i in range(episodes)
    ]
    horizon, action_dim = int(policy.horizon), int(policy.primitive_action_dim)
    policy.set_training_mode(False)
    with isolated_rng(seed), th.no_grad():
        queue = ActionQueue.empty(slots, horizon, action_dim)
        current = [-1] * slots  # the episode each env runs (-1: none left)
        generators: list[th.Generator | None] = [None] * slots
        observations: list[np.ndarray | None] = [None] * slots
        pending = iter(range(episodes))

        def start_next(slot: int) -> None:
            episode = next(pending, -1)
            current[slot] = episode
            if episode < 0:
                return
            observations[slot], _ = envs[slot].reset(seed=seed + episode)
            generators[slot] = th.Generator().manual_seed(seed + episode)
            queue.reset(np.arange(slots) == slot)

        for slot in range(slots):
            start_next(slot)
        while any(episode >= 0 for episode in current):
            active = np.array([episode >= 0 for episode in current])
            need = queue.needs_chunk() & active
            if need.any():
                rows = np.flatnonzero(need)
                obs = policy.obs_to_tensor(np.stack([observations[r] for r in rows]))[0].float()
                noise = (
                    None
                    if deterministic
                    else th.stack([_episode_noise(policy, generators[r]) for r in rows]).to(obs.device)  # type: ignore[arg-type]
                )
                chunks = policy.sample_chunks(obs, deterministic, noise=noise).cpu().numpy()
                queue.push(need, chunks.reshape(-1, horizon, action_dim))
            queue.cursor[~active] = 0  # idle envs pop a placeholder that is never stepped
            scaled = queue.pop()
            actions = policy.unscale_action(scaled.astype(np.float32))
            for slot in np.flatnonzero(active):
                result = results[current[slot]]
                if record_steps:
                    result.observations.append(np.asarray(observations[slot], dtype=np.float32).reshape(-1))  # type: ignore[union-attr]
                    result.actions.append(np.asarray(policy.scale_action(actions[slot]), dtype=np.float32))  # type: ignore[union-attr]
                observations[slot], reward, terminated, truncated, info = envs[slot].step(actions[slot])
                result.episode_return += float(reward)
                result.length += 1
                if record_steps:
                    result.rewards.append(float(reward))  # type: ignore[union-attr]
                if terminated or truncated:
                    result.success = success_flag(info)
                    result.terminated, result.truncated = bool(terminated), bool(truncated and not terminated)
                    start_next(slot)
    return results


def evaluate_episodes(
    policy: Any, envs: Sequence[gym.Env], episodes: int, seed: int, deterministic: bool = False
) -> EvaluationRecord:
    """One evaluation: :func:`run_episodes`, summarised as an :class:`EvaluationRecord`.

    :param policy: a :class:`~sb3_cfp.common.policies.FlowPolicy`
    :param envs: copies of one env, stepped side by side (one env: every episode exactly; see the module docstring)
    :param episodes: number of episodes
    :param seed: seed of episode 0 (episode ``i``: ``seed + i``, for its start state and its noise)
    :param deterministic: the deterministic policy instead of the paper's stochastic one (no noise drawn)
    :return: the record; an env that reports no success counts as a failure
    """
    start = time.perf_counter()
    ran = run_episodes(policy, envs, episodes, seed, deterministic)
    successes = [int(bool(episode.success)) for episode in ran]
    returns = [episode.episode_return for episode in ran]
    return EvaluationRecord(
        success_rate=float(np.mean(successes)),
        return_mean=float(np.mean(returns)),
        episodes=len(ran),
        successes=successes,
        returns=returns,
        lengths=[episode.length for episode in ran],
        wall_s=time.perf_counter() - start,
    )
