"""Task-directed OGBench cube demonstrations: the scripted pick-and-place oracle of the ogbench wheel, run on one
singletask's start states and aimed at that task's goal, with the oracle's noise turned up.

The official OGBench data are task-agnostic 'play' (:mod:`sb3_cfp.sources.ogbench.generate`). At CPU scale a policy
cloned from a few hundred play episodes solves no singletask (docs/results.md, "Probes"), so there is nothing for
online fine-tuning to improve. These demonstrations are the OGBench counterpart of the scripted Robomimic demos: each
episode starts from the task's own initial state distribution (ogbench's ``mode='task'`` reset) and the
:class:`~ogbench.manipspace.oracles.plan.cube_plan.CubePlanOracle` moves, one at a time, the cube farthest from its
goal to its goal, with temporally correlated noise (``noise`` scales the upstream per-axis noise; the play data use
0.1). An episode ends when the oracle has finished its last plan (the arm then stands clear of the placed cube, so
the goal state appears in the data and the loader's reward and mask see it) or at the time limit; failed attempts
are kept, so the data are suboptimal, not filtered. A task whose cubes must be placed in a particular order (a stack)
is still attempted farthest cube first, so it may rarely be solved; ``demos.json`` counts the successes.

Files carry the 'play' names (``<domain>-play-v0.npz`` / ``-val.npz``) in their own directory, so
:func:`~sb3_cfp.sources.ogbench.load.load_ogbench` reads them unchanged (its ``dataset_dir``), and a ``demos.json``
beside them records what they are. They are synthetic and are not the official OGBench data.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_cfp.datasets.provenance import DEMOS_FILE
from sb3_cfp.sources.ogbench.episodes import (
    FILE_DTYPES,
    check_no_overwrite,
    episode_seeds,
    split_sizes,
    write_npz_atomic,
)
from sb3_cfp.sources.ogbench.facts import CUBE_DOMAINS, OGBenchId, parse_ogbench_id

DEFAULT_NOISE = 0.3
"""Oracle noise of the demonstrations (3x the play data's 0.1: about 90% of cube-double task 1 attempts succeed)."""

METADATA_FILE = DEMOS_FILE
"""The metadata file beside the demonstrations (read by the experiments report for its figure titles)."""


@dataclasses.dataclass(frozen=True)
class DemoResult:
    """What :func:`generate_task_demos` wrote.

    :param train_path: the train file
    :param val_path: the val file
    :param num_train_episodes: train episodes
    :param num_val_episodes: val episodes
    :param num_train_successes: train episodes that ended with the task solved
    :param num_rows: rows written (both splits)
    :param seconds: wall time
    """

    train_path: Path
    val_path: Path
    num_train_episodes: int
    num_val_episodes: int
    num_train_successes: int
    num_rows: int
    seconds: float


def check_cube_task(env_id: str) -> OGBenchId:
    """Parse ``env_id`` and check that it is a cube singletask (the only ones the pick-and-place oracle can solve).

    :raises ValueError: an unknown id or another domain
    """
    parsed = parse_ogbench_id(env_id)
    if parsed.domain not in CUBE_DOMAINS:
        raise ValueError(
            f"{env_id}: task demonstrations exist for the cube domains {list(CUBE_DOMAINS)} only "
            f"(the pick-and-place oracle); {parsed.domain} has buttons, a drawer or a window"
        )
    return parsed


def farthest_cube(block_xyzs: np.ndarray, goal_xyzs: np.ndarray) -> int:
    """The cube to move next: the one farthest from its goal.

    :param block_xyzs: ``(num_cubes, 3)`` cube positions
    :param goal_xyzs: ``(num_cubes, 3)`` goal positions
    """
    return int(np.argmax(np.linalg.norm(block_xyzs - goal_xyzs, axis=-1)))


class TaskDemoCollector:
    """Collects demonstrations of one cube singletask with one env (``terminate_at_goal=False``).

    :param env_id: a cube singletask id, e.g. ``cube-double-play-singletask-task1-v0``
    :param noise: oracle noise (upstream play: 0.1)
    :param noise_smoothing: oracle noise smoothing (upstream: 0.5)
    :param max_episode_steps: time limit per episode; ``None``: the singletask's own (e.g. 500)
    """

    def __init__(
        self, env_id: str, noise: float, noise_smoothing: float = 0.5, max_episode_steps: int | None = None
    ) -> None:
        from ogbench.manipspace.oracles.plan.cube_plan import CubePlanOracle

        from sb3_cfp.sources.ogbench.env import make_ogbench_base_env

        parsed = check_cube_task(env_id)
        if noise < 0:
            raise ValueError(f"noise must be >= 0, got {noise}")
        limit = parsed.spec.time_limit if max_episode_steps is None else max_episode_steps
        if limit < 2:
            raise ValueError(f"max_episode_steps must be >= 2, got {limit}")
        self.max_episode_steps = limit
        self.env = make_ogbench_base_env(
            parsed.ogbench_env_id, terminate_at_goal=False, max_episode_steps=limit, disable_env_checker=True
        )
        self.oracle = CubePlanOracle(env=self.env, noise=noise, noise_smoothing=noise_smoothing)

    def _with_target(self, info: dict[str, Any]) -> dict[str, Any]:
        """``info`` plus the target keys the oracle reads (ogbench sets them only in data-collection mode)."""
        from ogbench.manipspace import lie

        env = self.env.unwrapped
        mocaps = env._cube_target_mocap_ids
        blocks = np.array([env._data.joint(f"object_joint_{i}").qpos[:3] for i in range(env._num_cubes)])
        goals = np.array([env._data.mocap_pos[m] for m in mocaps])
        target = farthest_cube(blocks, goals)
        info = dict(info)
        info["privileged/target_block"] = target
        info["privileged/target_block_pos"] = goals[target].copy()
        info["privileged/target_block_yaw"] = np.array(
            [lie.SO3(wxyz=env._data.mocap_quat[mocaps[target]]).compute_yaw_radians()]
        )
        return info

    def rollout(self, env_seed: int, numpy_seed: int) -> tuple[dict[str, np.ndarray], bool]:
        """Run one demonstration.

        :param env_seed: seed of ``env.reset`` (the task's start-state noise)
        :param numpy_seed: seed of the global ``np.random`` (the oracle's plan timing, arm goal and noise)
        :return: the episode's rows (the play files' keys and dtypes) and whether it ended with the task solved
        """
        np.random.seed(numpy_seed)
        ob, info = self.env.reset(seed=env_seed)
        info = self._with_target(info)
        self.oracle.reset(ob, info)
        rows: dict[str, list[Any]] = {k: [] for k in ("observations", "actions", "terminals", "qpos", "qvel")}
        done = False
        while not done:
            action = np.clip(np.asarray(self.oracle.select_action(ob, info)), -1.0, 1.0)
            next_ob, _, _, truncated, info = self.env.step(action)
            info = self._with_target(info)
            if self.oracle.done and not info["success"]:
                self.oracle.reset(next_ob, info)  # the next cube (or a retry of a dropped one)
                finished = False
            else:
                finished = self.oracle.done
            done = bool(finished or truncated)
            rows["observations"].append(ob)
            rows["actions"].append(action)
            rows["terminals"].append(done)
            rows["qpos"].append(info["prev_qpos"])
            rows["qvel"].append(info["prev_qvel"])
            ob = next_ob
        return {k: np.asarray(v, dtype=FILE_DTYPES[k]) for k, v in rows.items()}, bool(info["success"])

    def close(self) -> None:
        self.env.close()


def _concatenate(episodes: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([e[k] for e in episodes]) for k in episodes[0]}


def generate_task_demos(
    env_id: str,
    out_dir: str | Path,
    num_episodes: int,
    noise: float = DEFAULT_NOISE,
    noise_smoothing: float = 0.5,
    max_episode_steps: int | None = None,
    seed: int = 0,
    overwrite: bool = False,
    progress: bool = True,
) -> DemoResult:
    """Write task-directed demonstrations of a cube singletask under the 'play' file names, with ``demos.json``.

    The output is a pure function of the arguments (each episode is seeded from ``seed``, its split and its index).

    :param env_id: a cube singletask id, e.g. ``cube-double-play-singletask-task1-v0``
    :param out_dir: output directory (give each dataset its own: the file names are the domain's)
    :param num_episodes: train episodes, >= 1; val gets ``num_episodes // 10``, at least 1
    :param noise: oracle noise (upstream play: 0.1)
    :param noise_smoothing: oracle noise smoothing (upstream: 0.5)
    :param max_episode_steps: time limit per episode; ``None``: the singletask's own
    :param seed: base seed, >= 0
    :param overwrite: replace existing files (checked before any work starts)
    :param progress: show a tqdm progress bar
    :return: the paths and counts written
    """
    start = time.perf_counter()
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    num_train, num_val = split_sizes(num_episodes)
    spec = check_cube_task(env_id).spec
    out = Path(out_dir).expanduser()
    train_path, val_path, meta_path = out / spec.train_file_name, out / spec.val_file_name, out / METADATA_FILE
    check_no_overwrite([train_path, val_path, meta_path], overwrite)
    collector = TaskDemoCollector(env_id, noise, noise_smoothing, max_episode_steps)
    from tqdm import tqdm

    splits: dict[str, list[dict[str, np.ndarray]]] = {"train": [], "val": []}
    successes = {"train": 0, "val": 0}
    try:
        with tqdm(total=num_train + num_val, desc=f"{spec.name} demos", unit="ep", disable=not progress) as bar:
            for split, count in (("train", num_train), ("val", num_val)):
                for index in range(count):
                    episode, solved = collector.rollout(*episode_seeds(seed, split, index))
                    splits[split].append(episode)
                    successes[split] += solved
                    bar.update(1)
    finally:
        collector.close()
    arrays = {split: _concatenate(episodes) for split, episodes in splits.items()}
    write_npz_atomic({val_path: arrays["val"], train_path: arrays["train"]}, overwrite=overwrite)
    num_rows = sum(len(a["terminals"]) for a in arrays.values())
    metadata = {
        "kind": "task-directed demonstrations (synthetic; not the official OGBench play data)",
        "env_id": env_id,
        "oracle": "ogbench CubePlanOracle, farthest cube first",
        "noise": noise,
        "noise_smoothing": noise_smoothing,
        "max_episode_steps": collector.max_episode_steps,
        "seed": seed,
        "train_episodes": num_train,
        "train_successes": successes["train"],
        "val_episodes": num_val,
        "val_successes": successes["val"],
        "rows": {split: int(len(a["terminals"])) for split, a in arrays.items()},
    }
    meta_path.write_text(json.dumps(metadata, indent=2) + "\n")
    return DemoResult(
        train_path=train_path,
        val_path=val_path,
        num_train_episodes=num_train,
        num_val_episodes=num_val,
        num_train_successes=successes["train"],
        num_rows=num_rows,
        seconds=time.perf_counter() - start,
    )


def add_parser(sub: Any) -> None:
    """Add the ``demos`` sub-command to the CLI's sub-parsers."""
    demos = sub.add_parser("demos", help="task-directed cube demonstrations (noisy oracle) under the play file names")
    demos.add_argument("--env", dest="env_id", required=True, help="cube singletask id")
    demos.add_argument("--num-episodes", type=int, required=True, help="train episodes")
    demos.add_argument("--noise", type=float, default=DEFAULT_NOISE, help=f"oracle noise (default {DEFAULT_NOISE})")
    demos.add_argument("--max-episode-steps", type=int, default=None, help="time limit (default: the task's)")
    demos.add_argument("--seed", type=int, default=0)
    demos.add_argument("--out", dest="out_dir", required=True, help="output directory (one per dataset)")
    demos.add_argument("--overwrite", action="store_true", help="replace existing files")
    demos.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")


def run_cli(options: dict[str, Any]) -> str:
    """Run the ``demos`` sub-command; return the line to print."""
    result = generate_task_demos(**options)
    return (
        f"wrote {result.train_path} ({result.num_train_episodes} episodes, {result.num_train_successes} solved) and "
        f"{result.val_path} ({result.num_val_episodes} episodes): {result.num_rows} rows, {result.seconds:.1f} s"
    )
