"""End to end on gymnasium-robotics + Minari: PointMaze_UMaze-v3 data created locally, FQL_CFP through all phases.

1. **Data.** A noisy waypoint controller (breadth-first search over the maze cells, then a PD controller towards the
   next cell centre) collects episodes on ``PointMaze_UMaze-v3`` with ``continuing_task=False`` (the episode
   terminates when the ball reaches the goal, sparse reward 1 there) and a 300-step time limit. The episodes are
   written as a local Minari dataset with :func:`sb3_cfp.sources.minari.load.write_minari_dataset`
   (``minari.create_dataset_from_buffers`` with the hdf5 backend; no jax, no network).
2. **Loading.** ``load_dataset("minari:<id>", dataset_dir=...)`` flattens the Dict observations in
   ``gymnasium.spaces.flatten`` order (``achieved_goal``, ``desired_goal``, ``observation``: 8-d) and checks them
   against the recorded env; :func:`sb3_cfp.sources.minari.env.make_minari_env` gives the matching flattened env.
3. **Training.** ``FQL_CFP``: offline BC-flow + distillation (no critic), fresh critic + warm-up on the offline
   data, then online fine-tuning; finally a short evaluation (success rate over a few episodes).

Run (about 1.5 minutes on one CPU core with the defaults)::

    OMP_NUM_THREADS=1 python examples/minari_pointmaze.py --dataset-dir /tmp/minari_datasets

The numbers are a smoke test with tiny budgets, not a benchmark.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

DATASET_ID = "sb3_cfp/pointmaze-umaze/waypoint-v0"
ENV_ID = "PointMaze_UMaze-v3"


class WaypointController:
    """A PD controller that follows the shortest cell path to the goal in a gymnasium-robotics point maze.

    :param maze: the env's ``unwrapped.maze`` (``maze_map``, ``cell_xy_to_rowcol``, ``cell_rowcol_to_xy``)
    :param kp: proportional gain on the position error
    :param kd: derivative gain on the velocity
    """

    def __init__(self, maze: Any, kp: float = 10.0, kd: float = 1.0) -> None:
        self.maze = maze
        self.kp = kp
        self.kd = kd
        self.free = np.asarray(maze.maze_map) != 1

    def _path(self, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]]:
        previous: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
        queue = collections.deque([start])
        while queue:
            cell = queue.popleft()
            if cell == goal:
                break
            r, c = cell
            for nxt in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if (
                    0 <= nxt[0] < self.free.shape[0]
                    and 0 <= nxt[1] < self.free.shape[1]
                    and self.free[nxt]
                    and nxt not in previous
                ):
                    previous[nxt] = cell
                    queue.append(nxt)
        if goal not in previous:
            raise RuntimeError(f"no path from cell {start} to cell {goal}")
        path, cell = [], goal
        while cell is not None:
            path.append(cell)
            cell = previous[cell]
        return path[::-1]

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        pos, vel, goal = obs["observation"][:2], obs["observation"][2:], obs["desired_goal"]
        start = tuple(int(x) for x in self.maze.cell_xy_to_rowcol(pos))
        goal_cell = tuple(int(x) for x in self.maze.cell_xy_to_rowcol(goal))
        path = self._path(start, goal_cell)
        # the next cell centre on the path; the goal itself once it is in this cell or the next one
        target = goal if len(path) <= 2 else self.maze.cell_rowcol_to_xy(np.array(path[1]))
        return np.clip(self.kp * (target - pos) - self.kd * vel, -1.0, 1.0)


def make_env() -> gym.Env:
    """``PointMaze_UMaze-v3`` that terminates at the goal (sparse reward), 300-step limit."""
    import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    return gym.make(ENV_ID, continuing_task=False, max_episode_steps=300)


def collect_episodes(env: gym.Env, num_episodes: int, noise_std: float, seed: int) -> tuple[list[Any], float]:
    """Run the noisy waypoint controller and return Minari episode buffers and the success rate.

    :param env: the (Dict-observation) PointMaze env
    :param num_episodes: episodes to collect
    :param noise_std: standard deviation of the Gaussian action noise
    :param seed: reset seed of the first episode (episode ``i`` uses ``seed + i``) and the noise seed
    """
    from minari.data_collector import EpisodeBuffer

    controller = WaypointController(env.unwrapped.maze)
    rng = np.random.default_rng(seed)
    buffers, successes = [], 0
    for i in range(num_episodes):
        obs, _ = env.reset(seed=seed + i)
        observations = {k: [np.array(v)] for k, v in obs.items()}
        actions, rewards, terminations, truncations = [], [], [], []
        while True:
            action = np.clip(controller(obs) + rng.normal(0.0, noise_std, size=2), -1.0, 1.0).astype(np.float32)
            obs, reward, terminated, truncated, _info = env.step(action)
            for k, v in obs.items():
                observations[k].append(np.array(v))
            actions.append(action)
            rewards.append(float(reward))
            terminations.append(bool(terminated))
            truncations.append(bool(truncated))
            if terminated or truncated:
                break
        successes += int(terminations[-1])
        buffers.append(
            EpisodeBuffer(
                id=i,
                seed=seed + i,
                observations={k: np.asarray(v) for k, v in observations.items()},
                actions=np.asarray(actions),
                rewards=np.asarray(rewards),
                terminations=np.asarray(terminations),
                truncations=np.asarray(truncations),
                infos={},
            )
        )
    return buffers, successes / num_episodes


def evaluate(model: Any, env: gym.Env, episodes: int, seed: int) -> float:
    """Success rate of ``model`` (deterministic actions) on a flattened env.

    :param model: an SB3 model
    :param env: the flattened env (``info["is_success"]``)
    :param episodes: number of episodes
    :param seed: reset seed of the first episode
    """
    successes = 0
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        done, info = False, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        successes += int(info.get("is_success", False))
    return successes / episodes


def main(argv: Sequence[str] | None = None) -> int:
    """Create the dataset (unless present), load it and train FQL_CFP through all phases.

    :param argv: command-line arguments
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--dataset-dir", default=None, help="Minari root (default: a fresh temporary directory)")
    parser.add_argument("--episodes", type=int, default=50, help="episodes in the created dataset")
    parser.add_argument("--noise", type=float, default=0.3, help="action noise of the data controller")
    parser.add_argument("--offline-steps", type=int, default=2000)
    parser.add_argument("--warmup-steps", type=int, default=500)
    parser.add_argument("--online-steps", type=int, default=1000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    from sb3_cfp import FQL_CFP
    from sb3_cfp.datasets import load_dataset
    from sb3_cfp.sources.minari.env import make_minari_env
    from sb3_cfp.sources.minari.facts import list_local_minari_datasets
    from sb3_cfp.sources.minari.load import write_minari_dataset

    dataset_dir = args.dataset_dir or tempfile.mkdtemp(prefix="sb3_cfp_minari_")
    start = time.perf_counter()
    if DATASET_ID in list_local_minari_datasets(dataset_dir):
        print(f"using the existing local dataset {DATASET_ID} under {dataset_dir}")
    else:
        env = make_env()
        buffers, rate = collect_episodes(env, args.episodes, args.noise, args.seed)
        write_minari_dataset(
            DATASET_ID,
            buffers,
            env,
            dataset_dir=dataset_dir,
            algorithm_name="noisy waypoint controller (sb3_cfp example)",
            author="sb3-cfp",
            description="PointMaze_UMaze-v3 (continuing_task=False), scripted waypoint data created locally",
        )
        env.close()
        print(f"created {DATASET_ID} under {dataset_dir}: {args.episodes} episodes, data success rate {rate:.0%}")

    dataset = load_dataset(f"minari:{DATASET_ID}", dataset_dir=dataset_dir)
    print(f"loaded {len(dataset)} transitions, obs dim {dataset.obs_dim}, action dim {dataset.action_dim}")
    env = make_minari_env(DATASET_ID, dataset_dir=dataset_dir)
    model = FQL_CFP(
        "MlpPolicy",
        env,
        dataset=dataset,
        offline_steps=args.offline_steps,
        warmup_steps=args.warmup_steps,
        batch_size=256,
        alpha=10.0,
        policy_kwargs=dict(net_arch=[256, 256]),
        learning_starts=0,
        seed=args.seed,
        verbose=0,
    )
    model.learn(args.online_steps)
    print(
        f"phases done: offline {model.offline_updates} updates, warm-up {model.warmup_updates} updates, "
        f"online {model.num_timesteps} env steps (phase now {model.phase!r})"
    )
    eval_env = make_minari_env(DATASET_ID, dataset_dir=dataset_dir)
    rate = evaluate(model, eval_env, args.eval_episodes, seed=10_000)
    print(f"evaluation success rate over {args.eval_episodes} episodes: {rate:.0%}")
    print(f"total {time.perf_counter() - start:.1f} s")
    env.close()
    eval_env.close()
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "disable")  # nothing renders: no GL library needed
    sys.exit(main())
