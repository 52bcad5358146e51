"""Gradient updates per second of every algorithm: O2O offline, CFP offline, online; and the CFP/O2O cost ratio.

Usage::

    python benchmarks/updates_per_second.py                       # paper sizes: 4 x 512, batch 256
    python benchmarks/updates_per_second.py --width 64 --depth 2 --batch 64 --steps 20 --algos fql qc

Data are synthetic with OGBench cube-double dimensions (obs 37, action 5) so that no simulator or dataset is
needed; the cost of an update does not depend on the values. Each measurement includes replay sampling
(chunks of h) and is the best of ``--repeats`` timed blocks after ``--warmup`` untimed updates.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces

from sb3_cfp import ALGORITHMS
from sb3_cfp.datasets import OfflineDataset


class ShapeEnv(gym.Env):
    """An env with the right spaces and trivial dynamics (only used to build the models)."""

    def __init__(self, obs_dim: int, action_dim: int) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (action_dim,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):  # type: ignore[override]
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):  # type: ignore[override]
        return np.zeros(self.observation_space.shape, np.float32), -1.0, False, False, {}


def synthetic_dataset(n: int, obs_dim: int, action_dim: int, episode_length: int = 1000) -> OfflineDataset:
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(n, obs_dim)).astype(np.float32)
    return OfflineDataset(
        observations=obs,
        actions=rng.uniform(-1, 1, (n, action_dim)).astype(np.float32),
        rewards=-np.ones(n, np.float32),
        next_observations=obs,
        terminals=(np.arange(n) % episode_length == episode_length - 1).astype(np.float32),
        masks=np.ones(n, np.float32),
        name="synthetic",
    )


def time_updates(step, steps: int, warmup: int, repeats: int) -> float:
    """Best updates/s over ``repeats`` blocks of ``steps`` calls of ``step`` (after ``warmup`` calls)."""
    for _ in range(warmup):
        step()
    best = 0.0
    for _ in range(repeats):
        if th.cuda.is_available():
            th.cuda.synchronize()
        start = time.perf_counter()
        for _ in range(steps):
            step()
        if th.cuda.is_available():
            th.cuda.synchronize()
        best = max(best, steps / (time.perf_counter() - start))
    return best


def benchmark(algo: str, args: argparse.Namespace) -> dict[str, float]:
    results = {}
    for paradigm in ("o2o", "cfp"):
        key = algo if paradigm == "o2o" else f"{algo}_cfp"
        cls = ALGORITHMS[key]
        kwargs = {"num_samples": args.num_samples} if algo == "qc" else {}
        model = cls(
            "MlpPolicy",
            ShapeEnv(args.obs_dim, args.action_dim),
            dataset=synthetic_dataset(args.dataset_size, args.obs_dim, args.action_dim),
            offline_steps=10**9,
            batch_size=args.batch,
            policy_kwargs=dict(net_arch=[args.width] * args.depth),
            device=args.device,
            seed=0,
            **kwargs,
        )
        model.ensure_offline_data()
        model.policy.set_training_mode(True)
        critic = paradigm == "o2o"

        def offline_step(model=model, critic=critic) -> None:
            batch = model.replay_buffer.sample(model.batch_size, source="offline")
            model._gradient_step(batch, critic=critic, q_loss=critic)

        results[f"offline_{paradigm}"] = time_updates(offline_step, args.steps, args.warmup, args.repeats)
        if paradigm == "o2o":
            # online updates: full objective, batches from offline + online data
            for _ in range(args.batch):
                obs = np.zeros((1, args.obs_dim), np.float32)
                model.replay_buffer.add(obs, obs, np.zeros((1, args.action_dim)), np.zeros(1), np.zeros(1), [{}])

            def online_step(model=model) -> None:
                batch = model.replay_buffer.sample(model.batch_size, source="all")
                model._gradient_step(batch, critic=True, q_loss=True)

            results["online"] = time_updates(online_step, args.steps, args.warmup, args.repeats)
    results["cfp_over_o2o_offline_cost"] = results["offline_o2o"] / results["offline_cfp"]
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=["fql", "qc", "qcfql", "qcfql_nstep"])
    parser.add_argument("--width", type=int, default=512)
    parser.add_argument("--depth", type=int, default=4)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--num-samples", type=int, default=32, help="QC best-of-N")
    parser.add_argument("--steps", type=int, default=20, help="updates per timed block")
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--obs-dim", type=int, default=37)
    parser.add_argument("--action-dim", type=int, default=5)
    parser.add_argument("--dataset-size", type=int, default=20_000)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    rows = {}
    header = f"{'algorithm':<12} {'O2O offline':>12} {'CFP offline':>12} {'online':>10} {'CFP/O2O cost':>13}"
    print(f"updates/s, {args.depth}x{args.width}, batch {args.batch}, {args.threads} thread(s), device {args.device}")
    print(header)
    for algo in args.algos:
        r = benchmark(algo, args)
        rows[algo] = r
        print(
            f"{algo:<12} {r['offline_o2o']:>12.2f} {r['offline_cfp']:>12.2f} {r['online']:>10.2f} "
            f"{r['cfp_over_o2o_offline_cost']:>13.3f}"
        )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "args": {k: str(v) for k, v in vars(args).items()},
            "machine": platform.platform(),
            "processor": platform.processor(),
            "torch": th.__version__,
        }
        args.out.write_text(json.dumps({"meta": meta, "results": rows}, indent=2))


if __name__ == "__main__":
    main()
