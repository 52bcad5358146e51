"""The paper's evaluation protocol, batched: N episodes on a few envs at once, one policy call per step for all.

The protocol is the references' (``ColinQiyangLi/qc@evaluation.py``, ``seohongpark/fql@evaluation.py``): the
stochastic policy (noise sampled), chunks executed open loop, and per episode the success flag of the **last** step's
``info`` (``info["success"]``, else ``info["is_success"]``). On top of it, this project fixes what an episode depends
on, so that evaluation points and runs can be compared episode by episode:

- episode ``i`` resets its env with seed ``seed + i`` (the same start states at every evaluation point);
- its policy noise comes from a generator of its own, seeded ``seed + i``, drawn in the order the episode needs it.

So an episode's outcome depends on the policy and ``seed + i`` only: not on the other episodes or their lengths,
nor on the random streams of training, which the evaluation leaves untouched
(:func:`~sb3_cfp.common.checkpoints.isolated_rng`).

``n_envs > 1`` runs that many episodes side by side with one policy call per step for all of them. It pays where
the policy call is the cost (QC's best-of-N); where the simulator step is (FQL on OGBench: about 95% of an
evaluation, measured in ``docs/benchmarks.md``) it saves little. A batched matmul rounds differently from the same
rows one at a time (the BLAS kernels block by batch size), so actions differ in the last bits and an episode can,
rarely, end differently; ``n_envs=1`` (the default) gives every episode exactly.

The envs step one after another in this process (the policy call is what batching saves; a run keeps to one core).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th

from sb3_cfp.common.checkpoints import isolated_rng
from sb3_cfp.common.chunking import ActionQueue


def episode_success(info: dict[str, Any]) -> bool:
    """The success flag of an episode's last ``info``: ``success``, else ``is_success``, else False.

    :param info: the last step's info
    """
    if "success" in info:
        return bool(info["success"])
    return bool(info.get("is_success", False))


def _episode_noise(policy: Any, generator: th.Generator) -> th.Tensor:
    """One state's policy noise (:meth:`~sb3_cfp.common.policies.FlowPolicy.target_noise`'s shape without the batch
    dim) from an episode's own generator."""
    return th.randn(policy.noise_shape, generator=generator)


def evaluate_episodes(
    policy: Any,
    make_env: Callable[[], Any],
    episodes: int,
    seed: int,
    n_envs: int = 1,
    deterministic: bool = False,
    envs: list[Any] | None = None,
) -> dict[str, Any]:
    """Run ``episodes`` episodes of ``policy`` with the protocol of the module docstring.

    :param policy: a :class:`~sb3_cfp.common.policies.FlowPolicy`
    :param make_env: builds one evaluation env (called up to ``n_envs`` times unless ``envs`` is given)
    :param episodes: number of episodes
    :param seed: seed of episode 0 (episode ``i``: ``seed + i``, for its start state and its noise)
    :param n_envs: envs stepped side by side (at most ``episodes``; see the module docstring)
    :param deterministic: the deterministic policy instead of the paper's stochastic one (no noise drawn)
    :param envs: envs to reuse (at least ``min(n_envs, episodes)``); they are not closed here
    :return: ``success_rate``, ``return_mean``, ``episodes`` and per episode ``successes``, ``returns``,
        ``lengths``, plus ``wall_s``
    """
    start = time.perf_counter()
    slots = max(1, min(int(n_envs), int(episodes)))
    envs = list(envs[:slots]) if envs is not None else [make_env() for _ in range(slots)]
    if len(envs) < slots:
        raise ValueError(f"{slots} evaluation envs are needed, {len(envs)} were given")
    successes = [False] * episodes
    returns = [0.0] * episodes
    lengths = [0] * episodes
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
                episode = current[slot]
                observations[slot], reward, terminated, truncated, info = envs[slot].step(actions[slot])
                returns[episode] += float(reward)
                lengths[episode] += 1
                if terminated or truncated:
                    successes[episode] = episode_success(info)
                    start_next(slot)
    return {
        "success_rate": float(np.mean(successes)),
        "return_mean": float(np.mean(returns)),
        "episodes": int(episodes),
        "successes": [int(s) for s in successes],
        "returns": returns,
        "lengths": lengths,
        "wall_s": time.perf_counter() - start,
    }
