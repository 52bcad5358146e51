"""Wall time of one evaluation (the paper's protocol, 50 episodes) before and after batching, paired on one core.

Two evaluators of the same policy on the same env id, timed in turn (round robin, ``--rounds`` times):

- ``sequential``: the evaluator the experiments used before batching: one env, one ``policy.predict`` call per env
  step with a batch of one, the policy noise drawn from the global torch stream (seeded once per evaluation);
- ``batched``: :func:`sb3_cfp.common.evaluation.evaluate_episodes` on ``--n-envs`` envs side by side, one policy
  call per step for all of them, each episode's noise from its own generator.

The two protocols draw the policy noise differently, so their episodes are not the same ones; the script reports
both success rates, and whether the batched protocol gives bit-identical episodes for ``n_envs = 1`` and
``--n-envs`` (it need not: a batched matmul rounds differently from the same rows one at a time). It also times
MuJoCo's physics step (``mujoco.mj_step``) inside one more evaluation of the default protocol (one env): its share of
that evaluation is a floor that no change keeping the episodes identical can go below. The policy is a
model of ``--algo`` after ``--offline-steps`` offline updates on the env's data (``--dataset-dir``), so the
episodes have the lengths of a real policy. The CPU model and flags are recorded.

Usage (one pinned core)::

    taskset -c 1 python benchmarks/evaluation_speed.py --env cube-double-play-singletask-task1-v0 \\
        --dataset-dir data/ogbench_demos/cube-double-task1 --offline-steps 3000 --out eval_speed.json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parent))
from updates_per_second import machine_record  # noqa: E402

import sb3_cfp  # noqa: E402,F401  (registers the env ids)
from sb3_cfp import registry  # noqa: E402
from sb3_cfp.common.checkpoints import isolated_rng  # noqa: E402
from sb3_cfp.common.evaluation import episode_success, evaluate_episodes  # noqa: E402


def sequential(model: Any, env: Any, episodes: int, seed: int) -> dict[str, Any]:
    """The pre-batching evaluator: one ``predict`` per env step, noise from the global torch stream."""
    start = time.perf_counter()
    successes, lengths = [], []
    with isolated_rng(seed):
        for episode in range(episodes):
            obs, info = env.reset(seed=seed + episode)
            state, episode_start, done, length = None, np.array([True]), False, 0
            while not done:
                action, state = model.predict(obs[None], state=state, episode_start=episode_start)
                episode_start = np.array([False])
                obs, _, terminated, truncated, info = env.step(action[0])
                done, length = bool(terminated or truncated), length + 1
            successes.append(int(episode_success(info)))
            lengths.append(length)
    return {"successes": successes, "lengths": lengths, "wall_s": time.perf_counter() - start}


@contextlib.contextmanager
def physics_timer() -> Iterator[dict[str, float]]:
    """Time every ``mujoco.mj_step`` call made inside the block (the simulator's physics step)."""
    import mujoco

    spent = {"s": 0.0, "calls": 0}
    step = mujoco.mj_step

    def timed(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return step(*args, **kwargs)
        finally:
            spent["s"] += time.perf_counter() - start
            spent["calls"] += 1

    mujoco.mj_step = timed
    try:
        yield spent
    finally:
        mujoco.mj_step = step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="cube-double-play-singletask-task1-v0")
    parser.add_argument("--dataset-dir", required=True)
    parser.add_argument("--algo", default="fql", choices=list(registry.KEYS))
    parser.add_argument("--offline-steps", type=int, default=3000)
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--depth", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--max-episode-steps", type=int, default=200)
    parser.add_argument("--n-envs", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=100_000)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    th.set_num_threads(1)

    def make_env() -> Any:
        return gym.make(args.env, max_episode_steps=args.max_episode_steps)

    cls = registry.algorithm_class(args.algo)
    model = cls(
        "MlpPolicy", make_env(), dataset_kwargs={"dataset_dir": args.dataset_dir}, offline_steps=args.offline_steps,
        batch_size=128, policy_kwargs=dict(net_arch=[args.width] * args.depth), seed=0, learning_starts=0,
    )  # fmt: skip
    model.pretrain()
    one_env, envs = make_env(), [make_env() for _ in range(args.n_envs)]
    times: dict[str, list[float]] = {"sequential": [], "batched": []}
    results: dict[str, Any] = {}
    for _ in range(args.rounds):
        old = sequential(model, one_env, args.episodes, args.seed)
        new = evaluate_episodes(model.policy, envs, args.episodes, args.seed)
        times["sequential"].append(old["wall_s"])
        times["batched"].append(new["wall_s"])
        results = {"sequential": old, "batched": new}
    with physics_timer() as physics:  # after the timed rounds, so that the timer does not touch them
        single = evaluate_episodes(model.policy, [one_env], args.episodes, args.seed)
    same = all(single[k] == results["batched"][k] for k in ("successes", "returns", "lengths"))
    median = {k: statistics.median(v) for k, v in times.items()}
    record = {
        "env": args.env,
        "algo": args.algo,
        "size": f"{args.depth}x{args.width}",
        "episodes": args.episodes,
        "n_envs": args.n_envs,
        "env_steps": {k: int(sum(v["lengths"])) for k, v in results.items()},
        "wall_s": times,
        "median_s": median,
        "batched_over_sequential": median["batched"] / median["sequential"],
        "success_rate": {k: float(np.mean(v["successes"])) for k, v in results.items()},
        "batched_identical_for_1_and_n_envs": same,
        # the evaluation of the protocol's default (one env): how much of it is MuJoCo's mj_step, which no change
        # that keeps the episodes identical can remove
        "physics": {
            "mj_step_s": physics["s"],
            "mj_step_calls": physics["calls"],
            "evaluation_s": single["wall_s"],
            "share": physics["s"] / single["wall_s"],
        },
        "machine": machine_record(None),
    }
    print(json.dumps({k: v for k, v in record.items() if k != "machine"}, indent=1))
    if args.out is not None:
        args.out.write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
