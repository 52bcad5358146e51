"""The built-in default job: FQL_CFP through offline -> warm-up -> online on an OGBench task, from scratch.

``python -m sb3_cfp.quickstart`` generates a small OGBench play dataset if it is absent (the scripted oracles
shipped with ogbench, seeded), trains FQL_CFP through its three phases, evaluates the success rate (stochastic
policy, as in the paper's protocol) after the warm-up and at fixed online intervals, and writes
``learning_curve.png`` / ``evaluations.json`` into ``--out``.

The default task is ``scene-play-singletask-task1-v0`` (open the drawer and the window). The budget is sized for
a 2-core CPU (about 12-15 minutes): 150 generated episodes, 3 x 256 networks and short phases. At this budget the
paper's sparse Scene reward gives the fresh critic too little signal to show anything, so the demo trains with
OGBench's dense singletask reward (``-(number of unsolved sub-tasks)``; ``--sparse`` restores the paper's
setting). It is a demonstration of the pipeline, not a reproduction of the paper's numbers (those need the full
1M + 1M-step runs of ``zoo_configs/`` on a GPU).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a success rate.

    :param successes: number of successful episodes
    :param trials: number of episodes
    :param z: normal quantile (1.96 for 95%)
    """
    if trials == 0:
        return 0.0, 0.0
    p = successes / trials
    denom = 1 + z**2 / trials
    centre = (p + z**2 / (2 * trials)) / denom
    half = z * np.sqrt(p * (1 - p) / trials + z**2 / (4 * trials**2)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def evaluate_success(model, env_id: str, episodes: int, seed: int, **env_kwargs) -> float:
    """Success rate over ``episodes`` episodes of a fresh env, with the stochastic policy and open-loop chunks."""
    import gymnasium as gym

    env = gym.make(env_id, **env_kwargs)
    successes = 0
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        state, start, done, info = None, np.array([True]), False, {}
        while not done:
            action, state = model.predict(obs[None], state=state, episode_start=start)
            start = np.array([False])
            obs, _, terminated, truncated, info = env.step(action[0])
            done = terminated or truncated
        successes += int(bool(info.get("success", info.get("is_success", False))))
    env.close()
    return successes / episodes


def plot_curve(points: list[dict], path: Path, title: str, bc_rate: float | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([p["online_steps"] for p in points])
    rate = np.array([p["success_rate"] for p in points])
    low = np.array([p["ci95"][0] for p in points])
    high = np.array([p["ci95"][1] for p in points])
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(steps, rate, marker="o", label="FQL_CFP success rate")
    ax.fill_between(steps, low, high, alpha=0.25, label="95% CI (Wilson)")
    if bc_rate is not None:
        ax.axhline(bc_rate, color="gray", linestyle="--", label="after critic-free pretraining")
    ax.set_xlabel("online environment steps (0 = after offline + warm-up)")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="scene-play-singletask-task1-v0")
    parser.add_argument("--data-dir", type=Path, default=Path("data/ogbench-quickstart"))
    parser.add_argument("--episodes", type=int, default=150, help="play episodes to generate if data are absent")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--offline-steps", type=int, default=10_000)
    parser.add_argument("--warmup-steps", type=int, default=5_000)
    parser.add_argument("--online-steps", type=int, default=3_000)
    parser.add_argument("--eval-every", type=int, default=1_500)
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--sparse", action="store_true", help="the paper's sparse Scene reward (default: dense)")
    parser.add_argument("--width", type=int, default=256)
    parser.add_argument("--depth", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--alpha", type=float, default=300.0, help="paper value for scene")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/quickstart"))
    args = parser.parse_args(argv)

    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch as th

    th.set_num_threads(args.threads)
    import gymnasium as gym
    from stable_baselines3.common.callbacks import BaseCallback

    from sb3_cfp import FQL_CFP
    from sb3_cfp.sources.ogbench.facts import domain_of
    from sb3_cfp.sources.ogbench.generate import generate_play_dataset
    from sb3_cfp.sources.ogbench.load import load_ogbench

    t0 = time.time()
    args.out.mkdir(parents=True, exist_ok=True)
    domain = domain_of(args.env)
    try:
        load_ogbench(args.env, dataset_dir=args.data_dir, sparse=args.sparse)
        print(f"[data] using the dataset in {args.data_dir}")
    except FileNotFoundError:
        print(f"[data] generating {args.episodes} {domain} play episodes into {args.data_dir} ({args.workers} workers)")
        generate_play_dataset(
            domain, out_dir=args.data_dir, num_episodes=args.episodes, seed=args.seed, num_workers=args.workers
        )
    print(f"[data] ready after {time.time() - t0:.0f} s")

    model = FQL_CFP(
        "MlpPolicy",
        gym.make(args.env, sparse=args.sparse),
        dataset=args.env,
        dataset_kwargs={"dataset_dir": str(args.data_dir), "sparse": args.sparse},
        offline_steps=args.offline_steps,
        warmup_steps=args.warmup_steps,
        alpha=args.alpha,
        batch_size=args.batch_size,
        policy_kwargs=dict(net_arch=[args.width] * args.depth),
        phase_log_interval=1000,
        seed=args.seed,
        verbose=1,
    )
    points: list[dict] = []

    def record(online_steps: int) -> None:
        rate = evaluate_success(
            model, args.env, args.eval_episodes, seed=10_000 + len(points) * 100, sparse=args.sparse
        )
        k = int(round(rate * args.eval_episodes))
        points.append(
            {
                "online_steps": online_steps,
                "success_rate": rate,
                "ci95": wilson_interval(k, args.eval_episodes),
                "elapsed_s": time.time() - t0,
            }
        )
        print(f"[eval] online step {online_steps:>6}: success rate {rate:.2f} ({k}/{args.eval_episodes})")

    model.pretrain_bc()
    bc_rate = evaluate_success(model, args.env, args.eval_episodes, seed=9_000, sparse=args.sparse)
    print(f"[eval] after critic-free pretraining (BC only): success rate {bc_rate:.2f}")

    class PeriodicEval(BaseCallback):
        def _on_training_start(self) -> None:
            record(0)  # after the warm-up (it runs before this callback)

        def _on_step(self) -> bool:
            if self.num_timesteps % args.eval_every == 0:
                record(self.num_timesteps)
            return True

    model.learn(args.online_steps, callback=PeriodicEval(), log_interval=10)
    result = {
        "after_offline_success_rate": bc_rate,
        "env": args.env,
        "algorithm": "FQL_CFP",
        "settings": vars(args) | {"data_dir": str(args.data_dir), "out": str(args.out)},
        "evaluations": points,
        "wall_time_s": time.time() - t0,
    }
    (args.out / "evaluations.json").write_text(json.dumps(result, indent=2))
    plot_curve(points, args.out / "learning_curve.png", f"FQL_CFP on {args.env}", bc_rate)
    model.save(args.out / "fql_cfp_model.zip")
    print(
        f"[done] success rate {bc_rate:.2f} after pretraining -> {points[0]['success_rate']:.2f} after warm-up -> "
        f"{points[-1]['success_rate']:.2f}"
        f" after {args.online_steps} online steps; {time.time() - t0:.0f} s; outputs in {args.out}"
    )


if __name__ == "__main__":
    main()
