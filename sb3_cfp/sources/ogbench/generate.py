"""OGBench manipulation 'play' data: a seeded, parallel generator with the scripted oracles shipped in ogbench.

Domains: ``cube-double``, ``cube-triple``, ``cube-quadruple``, ``puzzle-4x4`` and ``scene``.

:func:`generate_play_dataset` (CLI ``python -m sb3_cfp.sources.ogbench generate``) follows the upstream recipe
(``seohongpark/ogbench@data_gen_scripts/generate_manipspace.py``): the scripted *Plan* oracles shipped in the ogbench
wheel (noise 0.1, smoothing 0.5), 1001-step episodes in ``mode='data_collection'`` with ``terminate_at_goal=False``,
a new random sub-task whenever the oracle finishes, per-episode ``p_stack`` ranges, scene's oracle mix and
"unhealthy" redo, puzzle's button oracle with the gripper always closed, and ``num_episodes // 10`` (at least 1)
validation episodes. Two additions make it reproducible: every episode gets its own seed, derived from the base seed,
the split and the episode index (the upstream ``--seed`` is unused), and episodes are independent, so the bytes
written do not depend on the number of worker processes. The files carry the official names
(``<domain>-play-v0.npz`` / ``-val.npz``), so :func:`sb3_cfp.sources.ogbench.load.load_ogbench` reads them like the
official ones. ogbench, mujoco and tqdm are imported only when data are generated.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_cfp.parallel import SINGLE_THREAD_ENV, process_pool
from sb3_cfp.sources.ogbench.episodes import (
    FILE_DTYPES,
    check_no_overwrite,
    episode_seeds,
    split_sizes,
    write_npz_atomic,
)
from sb3_cfp.sources.ogbench.facts import DATA_DIR, DOMAINS, Domain, domain_of

ORACLE_NOISE = 0.1
ORACLE_NOISE_SMOOTHING = 0.5
DEFAULT_MAX_EPISODE_STEPS = 1001
SCENE_MAX_ATTEMPTS = 100
"""Upper bound on scene redos of one episode (upstream retries forever; none was seen in 30 episodes)."""


@dataclasses.dataclass(frozen=True)
class EpisodeJob:
    """One episode to collect.

    :param split: ``"train"`` or ``"val"``
    :param index: episode index within the split
    """

    split: str
    index: int


@dataclasses.dataclass(frozen=True)
class GenerationResult:
    """What :func:`generate_play_dataset` wrote.

    :param train_path: the train file
    :param val_path: the val file
    :param num_train_episodes: train episodes
    :param num_val_episodes: val episodes
    :param num_steps: rows written (train + val)
    :param num_redos: scene episodes re-collected after failing the health check
    :param seconds: wall time of the whole call
    """

    train_path: Path
    val_path: Path
    num_train_episodes: int
    num_val_episodes: int
    num_steps: int
    num_redos: int
    seconds: float


def draw_p_stack(spec: Domain) -> float:
    """Per-episode stacking probability, drawn from the global ``np.random`` as upstream.

    :param spec: the domain
    """
    if spec.p_stack_range is None:
        return 0.5
    return float(np.random.uniform(*spec.p_stack_range))


def scene_episode_is_healthy(qpos: np.ndarray) -> bool:
    """Upstream scene health check: the cube stays in view unless it is in the drawer.

    :param qpos: the episode's ``qpos`` rows, shape (T, 25); the cube position is ``qpos[:, 14:17]``
    """
    xyz = qpos[:, 14:17]
    too_far_right = bool((xyz[:, 1] >= 0.29).any())
    too_far_left = bool(((xyz[:, 1] <= -0.3) & ((xyz[:, 2] < 0.06) | (xyz[:, 2] > 0.08))).any())
    return not (too_far_right or too_far_left)


def _make_play_oracles(domain: str, env: Any) -> dict[str, Any]:
    """The upstream 'play' oracles of ``domain``, keyed by ``info['privileged/target_task']``."""
    from ogbench.manipspace.oracles.plan.button_plan import ButtonPlanOracle
    from ogbench.manipspace.oracles.plan.cube_plan import CubePlanOracle
    from ogbench.manipspace.oracles.plan.drawer_plan import DrawerPlanOracle
    from ogbench.manipspace.oracles.plan.window_plan import WindowPlanOracle

    noise = {"noise": ORACLE_NOISE, "noise_smoothing": ORACLE_NOISE_SMOOTHING}
    if domain.startswith("cube"):
        return {"cube": CubePlanOracle(env=env, **noise)}
    if domain == "scene":
        return {
            "cube": CubePlanOracle(env=env, **noise),
            "button": ButtonPlanOracle(env=env, **noise),
            "drawer": DrawerPlanOracle(env=env, **noise),
            "window": WindowPlanOracle(env=env, **noise),
        }
    if domain.startswith("puzzle"):
        return {"button": ButtonPlanOracle(env=env, gripper_always_closed=True, **noise)}
    raise ValueError(f"no play oracles for domain {domain!r}")


class PlayCollector:
    """Collects 'play' episodes of one domain with one data-collection env (one per process).

    :param domain: the domain
    :param max_episode_steps: rows per episode (upstream: 1001)
    """

    def __init__(self, domain: str, max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS) -> None:
        from sb3_cfp.sources.ogbench.env import make_ogbench_base_env

        if max_episode_steps < 2:
            raise ValueError(f"max_episode_steps must be >= 2, got {max_episode_steps}")
        self.spec = DOMAINS[domain]
        self.max_episode_steps = max_episode_steps
        self.env = make_ogbench_base_env(
            f"{domain}-v0",
            terminate_at_goal=False,
            mode="data_collection",
            max_episode_steps=max_episode_steps,
            disable_env_checker=True,
        )
        self.oracles = _make_play_oracles(domain, self.env)

    def collect(self, job: EpisodeJob, seed: int) -> tuple[dict[str, np.ndarray], int]:
        """Collect one episode, redoing unhealthy scene episodes with fresh seeds.

        :param job: which episode
        :param seed: base seed
        :return: the episode arrays (upstream keys and dtypes) and the number of redos
        """
        max_attempts = SCENE_MAX_ATTEMPTS if self.spec.name == "scene" else 1
        for attempt in range(max_attempts):
            episode = self.rollout(*episode_seeds(seed, job.split, job.index, attempt))
            if self.spec.name != "scene" or scene_episode_is_healthy(episode["qpos"]):
                return episode, attempt
        raise RuntimeError(
            f"scene episode {job} failed the health check {max_attempts} times in a row (seed {seed}); "
            "this should not happen with the upstream oracles"
        )

    def rollout(self, env_seed: int, numpy_seed: int) -> dict[str, np.ndarray]:
        """Run one episode with the oracles (upstream loop) and return its rows.

        :param env_seed: seed of ``env.reset``
        :param numpy_seed: seed of the global ``np.random`` (oracle plans and noise, ``p_stack``)
        """
        env = self.env
        np.random.seed(numpy_seed)
        ob, info = env.reset(seed=env_seed)
        p_stack = draw_p_stack(self.spec)
        oracle = self.oracles[str(info["privileged/target_task"])]
        oracle.reset(ob, info)

        rows: dict[str, list[Any]] = {k: [] for k in ("observations", "actions", "terminals", "qpos", "qvel")}
        if self.spec.has_button_states:
            rows["button_states"] = []
        done = False
        while not done:
            action = np.clip(np.asarray(oracle.select_action(ob, info)), -1.0, 1.0)
            next_ob, _, terminated, truncated, info = env.step(action)
            done = bool(terminated or truncated)
            if oracle.done:
                # The sub-task is over: draw a new random target and switch to its oracle.
                oracle_ob, oracle_info = env.unwrapped.set_new_target(p_stack=p_stack)
                oracle = self.oracles[str(oracle_info["privileged/target_task"])]
                oracle.reset(oracle_ob, oracle_info)
            rows["observations"].append(ob)
            rows["actions"].append(action)
            rows["terminals"].append(done)
            # prev_* describe s_t, the state the row's observation was computed from.
            rows["qpos"].append(info["prev_qpos"])
            rows["qvel"].append(info["prev_qvel"])
            if self.spec.has_button_states:
                rows["button_states"].append(info["prev_button_states"])
            ob = next_ob
        if len(rows["terminals"]) != self.max_episode_steps:
            raise RuntimeError(
                f"{self.spec.name}: an episode ended after {len(rows['terminals'])} steps, expected "
                f"{self.max_episode_steps} (terminate_at_goal=False should only truncate)"
            )
        return {k: np.asarray(v, dtype=FILE_DTYPES[k]) for k, v in rows.items()}

    def close(self) -> None:
        self.env.close()


_WORKER_COLLECTOR: PlayCollector | None = None


def _init_worker(domain: str, max_episode_steps: int) -> None:
    global _WORKER_COLLECTOR
    for var in SINGLE_THREAD_ENV:  # unpinned OpenBLAS threads spin and kill the speed-up
        if os.environ.get(var) != "1":
            raise RuntimeError(f"generator worker started with {var}={os.environ.get(var)!r}; expected '1'")
    _WORKER_COLLECTOR = PlayCollector(domain, max_episode_steps)


def _collect_in_worker(job_and_seed: tuple[EpisodeJob, int]) -> tuple[dict[str, np.ndarray], int]:
    if _WORKER_COLLECTOR is None:
        raise RuntimeError("generator worker was not initialised")
    return _WORKER_COLLECTOR.collect(*job_and_seed)


def _iter_episodes(
    domain: str, max_episode_steps: int, jobs: Sequence[EpisodeJob], seed: int, num_workers: int
) -> Iterator[tuple[dict[str, np.ndarray], int]]:
    """Yield the episodes of ``jobs`` in order, collected in-process or by ``num_workers`` spawned processes."""
    if num_workers == 1:
        collector = PlayCollector(domain, max_episode_steps)
        try:
            for job in jobs:
                yield collector.collect(job, seed)
        finally:
            collector.close()
        return
    with process_pool(num_workers, initializer=_init_worker, initargs=(domain, max_episode_steps)) as pool:
        yield from pool.map(_collect_in_worker, [(job, seed) for job in jobs])


class _SplitArrays:
    """Preallocated file arrays of one split (episodes have a fixed length), filled in episode order."""

    def __init__(self, num_episodes: int, episode_length: int) -> None:
        self.num_episodes = num_episodes
        self.episode_length = episode_length
        self.arrays: dict[str, np.ndarray] = {}

    def put(self, index: int, episode: Mapping[str, np.ndarray]) -> None:
        if not self.arrays:
            total = self.num_episodes * self.episode_length
            self.arrays = {k: np.empty((total, *v.shape[1:]), dtype=v.dtype) for k, v in episode.items()}
        start = index * self.episode_length
        for key, value in episode.items():
            self.arrays[key][start : start + self.episode_length] = value


def generate_play_dataset(
    env: str,
    out_dir: str | os.PathLike[str] | None = None,
    num_episodes: int | None = None,
    max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS,
    seed: int = 0,
    num_workers: int = 1,
    overwrite: bool = False,
    progress: bool = True,
) -> GenerationResult:
    """Generate the 'play' train and val files of one domain, under the official file names.

    The output is a pure function of ``(env's domain, num_episodes, max_episode_steps, seed)``: the same arguments
    give identical bytes whatever ``num_workers`` is.

    :param env: a domain (``cube-double``) or any id that maps to one (``cube-double-play-singletask-task2-v0``)
    :param out_dir: output directory; ``None``: :data:`~sb3_cfp.sources.ogbench.facts.DATA_DIR`
    :param num_episodes: train episodes; ``None``: the upstream size (1000 / 3000 / 5000); val gets
        ``num_episodes // 10``, at least 1
    :param max_episode_steps: rows per episode (upstream: 1001, i.e. 1000 transitions)
    :param seed: base seed
    :param num_workers: processes; 1 runs in this process
    :param overwrite: replace existing files (checked before any work starts)
    :param progress: show a tqdm progress bar
    :return: the paths and counts written
    """
    start = time.perf_counter()
    spec = DOMAINS[domain_of(env)]
    num_train, num_val = split_sizes(spec.num_episodes if num_episodes is None else num_episodes)
    if num_workers < 1:
        raise ValueError(f"num_workers must be >= 1, got {num_workers}")
    if max_episode_steps < 2:
        raise ValueError(f"max_episode_steps must be >= 2, got {max_episode_steps}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    out = DATA_DIR.resolve(out_dir)
    train_path, val_path = out / spec.train_file_name, out / spec.val_file_name
    check_no_overwrite([train_path, val_path], overwrite)

    jobs = [EpisodeJob("train", i) for i in range(num_train)] + [EpisodeJob("val", i) for i in range(num_val)]
    splits = {"train": _SplitArrays(num_train, max_episode_steps), "val": _SplitArrays(num_val, max_episode_steps)}
    num_redos = 0
    from tqdm import tqdm

    episodes = _iter_episodes(spec.name, max_episode_steps, jobs, seed, min(num_workers, len(jobs)))
    with (
        tqdm(total=len(jobs), desc=f"{spec.name} play", unit="ep", disable=not progress) as bar,
        contextlib.closing(episodes),
    ):
        for job, (episode, redos) in zip(jobs, episodes):
            splits[job.split].put(job.index, episode)
            num_redos += redos
            bar.update(1)
            if progress:
                elapsed = max(bar.format_dict["elapsed"], 1e-9)
                bar.set_postfix(steps_per_s=f"{bar.n * max_episode_steps / elapsed:.0f}", redos=num_redos)
    write_npz_atomic({val_path: splits["val"].arrays, train_path: splits["train"].arrays}, overwrite=overwrite)
    return GenerationResult(
        train_path=train_path,
        val_path=val_path,
        num_train_episodes=num_train,
        num_val_episodes=num_val,
        num_steps=len(jobs) * max_episode_steps,
        num_redos=num_redos,
        seconds=time.perf_counter() - start,
    )


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m sb3_cfp.sources.ogbench`` argument parser."""
    parser = argparse.ArgumentParser(prog="python -m sb3_cfp.sources.ogbench", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("generate", help="generate <domain>-play-v0.npz and <domain>-play-v0-val.npz")
    gen.add_argument("--env", required=True, help=f"domain or singletask id ({', '.join(DOMAINS)})")
    gen.add_argument("--num-episodes", type=int, default=None, help="train episodes (default: upstream size)")
    gen.add_argument("--max-episode-steps", type=int, default=DEFAULT_MAX_EPISODE_STEPS)
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--workers", dest="num_workers", type=int, default=1, help="worker processes")
    gen.add_argument("--out", dest="out_dir", default=None, help=f"output dir (default: {DATA_DIR.describe()})")
    gen.add_argument("--overwrite", action="store_true", help="replace existing files")
    gen.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    from sb3_cfp.sources.ogbench import demos

    demos.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point.

    :param argv: arguments (default: ``sys.argv[1:]``)
    :return: the exit status
    """
    parser = build_parser()
    options = vars(parser.parse_args(argv))
    command = options.pop("command")  # the parser's destinations are the generators' parameter names
    if command == "demos":
        from sb3_cfp.sources.ogbench import demos

        try:
            print(demos.run_cli(options))
        except (ValueError, FileExistsError) as exc:
            parser.error(str(exc))
        return 0
    try:
        result = generate_play_dataset(**options)
    except (ValueError, FileExistsError) as exc:
        parser.error(str(exc))
    print(
        f"wrote {result.train_path} ({result.num_train_episodes} episodes) and {result.val_path} "
        f"({result.num_val_episodes} episodes): {result.num_steps} steps, {result.num_redos} redos, "
        f"{result.seconds:.1f} s ({result.num_steps / result.seconds:.0f} steps/s)"
    )
    return 0
