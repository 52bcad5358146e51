"""OGBench manipulation 'play' data: a seeded, parallel generator and a loader for the singletask ids.

Domains: ``cube-double``, ``cube-triple``, ``cube-quadruple``, ``puzzle-4x4`` and ``scene``.

**Generation** (:func:`generate_play_dataset`, CLI ``python -m sb3_cfp.datasets.ogbench generate``) follows the
upstream recipe (``seohongpark/ogbench@data_gen_scripts/generate_manipspace.py``): the scripted *Plan* oracles shipped
in the ogbench wheel (noise 0.1, smoothing 0.5), 1001-step episodes in ``mode='data_collection'`` with
``terminate_at_goal=False``, a new random sub-task whenever the oracle finishes, per-episode ``p_stack`` ranges,
scene's oracle mix and "unhealthy" redo, puzzle's button oracle with the gripper always closed, and
``num_episodes // 10`` (at least 1) validation episodes. Two additions make it reproducible: every episode gets its own
seed, derived from the base seed, the split and the episode index (the upstream ``--seed`` is unused), and episodes
are independent, so the bytes written do not depend on the number of worker processes.

**Loading** (:func:`load_ogbench`) reads the official or generated ``<domain>-play-v0.npz`` /
``<domain>-play-v0-val.npz`` files (or a directory of ``*.npz`` shards, e.g. ``cube-quadruple-play-100m-v0``),
relabels rewards and masks with ogbench's own ``relabel_dataset`` for the task of the env id, and returns an
:class:`~sb3_cfp.datasets.core.OfflineDataset`. It never downloads anything. See ``docs/ogbench.md``.

The id grammar and the env facts (:func:`~sb3_cfp.envs.ogbench.parse_ogbench_id`,
:data:`~sb3_cfp.envs.ogbench.OGBENCH_DOMAINS`) live in :mod:`sb3_cfp.envs.ogbench`, which imports neither ogbench nor
mujoco; ogbench, mujoco and tqdm are imported here only when data are generated or loaded.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import multiprocessing
import os
import re
import sys
import time
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_cfp.datasets.core import DatasetError, OfflineDataset, clip_actions, sparsify_rewards
from sb3_cfp.envs.ogbench import OGBENCH_DOMAINS, OGBenchId, domain_of, parse_ogbench_id, resolve_sparse

ENV_VAR_DATA_DIR = "SB3_CFP_OGBENCH_DIR"
"""Environment variable that overrides the default data directory."""
DEFAULT_DATA_DIR = "~/.ogbench/data"
"""Default data directory (ogbench's own default)."""
OFFICIAL_DATA_URL = "https://rail.eecs.berkeley.edu/datasets/ogbench"
"""Where the official files can be fetched by hand (this module never downloads)."""
THREAD_ENV_VARS: tuple[str, ...] = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""BLAS thread variables pinned to 1 in generator workers (unpinned OpenBLAS threads spin and kill the speed-up)."""

SPLITS: tuple[str, ...] = ("train", "val")
ORACLE_NOISE = 0.1
ORACLE_NOISE_SMOOTHING = 0.5
DEFAULT_MAX_EPISODE_STEPS = 1001
SCENE_MAX_ATTEMPTS = 100
"""Upper bound on scene redos of one episode (upstream retries forever; none was seen in 30 episodes)."""


@dataclasses.dataclass(frozen=True)
class PlayDataSpec:
    """Static facts about the 'play' data of one domain (checked against the envs in the tests).

    :param domain: domain name, e.g. ``"cube-double"``
    :param num_episodes: upstream number of train episodes
    :param p_stack_range: ``(low, high)`` of the per-episode uniform stacking probability; ``None``: the upstream
        constant 0.5 (scene; unused by puzzle)
    :param qpos_dim: ``len(qpos)`` (the ``qpos`` key of the files)
    :param qvel_dim: ``len(qvel)``
    :param num_buttons: width of ``button_states`` (0: the files have no such key)
    """

    domain: str
    num_episodes: int
    p_stack_range: tuple[float, float] | None
    qpos_dim: int
    qvel_dim: int
    num_buttons: int

    @property
    def obs_dim(self) -> int:
        return OGBENCH_DOMAINS[self.domain].obs_dim

    @property
    def dataset_name(self) -> str:
        """Upstream dataset name, e.g. ``cube-double-play-v0``."""
        return f"{self.domain}-play-v0"

    @property
    def train_file_name(self) -> str:
        return f"{self.dataset_name}.npz"

    @property
    def val_file_name(self) -> str:
        return f"{self.dataset_name}-val.npz"

    @property
    def has_button_states(self) -> bool:
        return self.num_buttons > 0


PLAY_DATA: dict[str, PlayDataSpec] = {
    spec.domain: spec
    for spec in (
        PlayDataSpec("cube-double", 1000, (0.0, 0.25), 28, 26, 0),
        PlayDataSpec("cube-triple", 3000, (0.05, 0.35), 35, 32, 0),
        PlayDataSpec("cube-quadruple", 5000, (0.1, 0.5), 42, 38, 0),
        PlayDataSpec("puzzle-4x4", 1000, None, 30, 30, 16),
        PlayDataSpec("scene", 1000, None, 25, 24, 2),
    )
}
"""Per-domain 'play' data facts, keyed like :data:`sb3_cfp.envs.ogbench.OGBENCH_DOMAINS`."""


def default_data_dir() -> Path:
    """``$SB3_CFP_OGBENCH_DIR`` if set, else ``~/.ogbench/data`` (user-expanded)."""
    return Path(os.environ.get(ENV_VAR_DATA_DIR) or DEFAULT_DATA_DIR).expanduser()


def split_sizes(num_episodes: int) -> tuple[int, int]:
    """Number of (train, val) episodes: val is ``num_episodes // 10`` but at least 1 (an empty val file crashes
    ogbench's loader).

    :param num_episodes: number of train episodes, >= 1
    """
    if num_episodes < 1:
        raise ValueError(f"num_episodes must be >= 1, got {num_episodes}")
    return num_episodes, max(1, num_episodes // 10)


# --------------------------------------------------------------------------------------------------------------------
# Generation
# --------------------------------------------------------------------------------------------------------------------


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


def episode_seeds(seed: int, split: str, index: int, attempt: int = 0) -> tuple[int, int]:
    """The ``(env_seed, numpy_seed)`` of one episode attempt, derived from the base seed only.

    ``env_seed`` goes to ``env.reset(seed=...)`` (scene layout, targets), ``numpy_seed`` to the global
    ``np.random`` that the oracles draw their plans and noise from.

    :param seed: base seed, >= 0
    :param split: ``"train"`` or ``"val"`` (separate streams, so the train episodes of a small set are a prefix of
        those of a larger one)
    :param index: episode index within the split
    :param attempt: redo counter (scene health check)
    """
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    state = np.random.SeedSequence([seed, SPLITS.index(split), index, attempt]).generate_state(2)
    return int(state[0]), int(state[1])


def draw_p_stack(spec: PlayDataSpec) -> float:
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
        import gymnasium
        import ogbench.manipspace  # noqa: F401  (registers the ogbench envs)

        if max_episode_steps < 2:
            raise ValueError(f"max_episode_steps must be >= 2, got {max_episode_steps}")
        self.spec = PLAY_DATA[domain]
        self.max_episode_steps = max_episode_steps
        self.env = gymnasium.make(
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
        max_attempts = SCENE_MAX_ATTEMPTS if self.spec.domain == "scene" else 1
        for attempt in range(max_attempts):
            episode = self.rollout(*episode_seeds(seed, job.split, job.index, attempt))
            if self.spec.domain != "scene" or scene_episode_is_healthy(episode["qpos"]):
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
                f"{self.spec.domain}: an episode ended after {len(rows['terminals'])} steps, expected "
                f"{self.max_episode_steps} (terminate_at_goal=False should only truncate)"
            )
        return {k: np.asarray(v, dtype=_FILE_DTYPES[k]) for k, v in rows.items()}

    def close(self) -> None:
        self.env.close()


_FILE_DTYPES: dict[str, Any] = {
    "observations": np.float32,
    "actions": np.float32,
    "terminals": bool,
    "qpos": np.float32,
    "qvel": np.float32,
    "button_states": np.int64,
}

_WORKER_COLLECTOR: PlayCollector | None = None


def _init_worker(domain: str, max_episode_steps: int) -> None:
    global _WORKER_COLLECTOR
    for var in THREAD_ENV_VARS:
        if os.environ.get(var) != "1":
            raise RuntimeError(f"generator worker started with {var}={os.environ.get(var)!r}; expected '1'")
    _WORKER_COLLECTOR = PlayCollector(domain, max_episode_steps)


def _collect_in_worker(job_and_seed: tuple[EpisodeJob, int]) -> tuple[dict[str, np.ndarray], int]:
    if _WORKER_COLLECTOR is None:
        raise RuntimeError("generator worker was not initialised")
    return _WORKER_COLLECTOR.collect(*job_and_seed)


@contextlib.contextmanager
def pinned_blas_threads() -> Iterator[None]:
    """Set the BLAS thread variables to 1 while the block runs (spawned workers inherit them), then restore."""
    saved = {var: os.environ.get(var) for var in THREAD_ENV_VARS}
    os.environ.update({var: "1" for var in THREAD_ENV_VARS})
    try:
        yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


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
    # 'spawn': fresh interpreters that read the pinned thread variables before numpy starts its BLAS threads.
    context = multiprocessing.get_context("spawn")
    with pinned_blas_threads():
        pool = context.Pool(num_workers, initializer=_init_worker, initargs=(domain, max_episode_steps))
    with pool:
        yield from pool.imap(_collect_in_worker, [(job, seed) for job in jobs], chunksize=1)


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


def write_npz_atomic(files: Mapping[Path, Mapping[str, np.ndarray]], overwrite: bool = False) -> None:
    """Write several ``.npz`` files (``np.savez_compressed``) so that none is ever half-written.

    Every file is first written to a hidden temporary file in the same directory; only when all are complete are
    they renamed into place, in the given order (put the train file last: its presence implies the val file's).

    :param files: target path -> arrays, in rename order
    :param overwrite: replace existing files; otherwise an existing target raises ``FileExistsError``
    """
    _check_no_overwrite(list(files), overwrite)
    temps: dict[Path, Path] = {}
    try:
        for path, arrays in files.items():
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            temps[path] = tmp
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **arrays)
                fh.flush()
                os.fsync(fh.fileno())
        _check_no_overwrite(list(files), overwrite)
        for path, tmp in temps.items():
            os.replace(tmp, path)
    finally:
        for tmp in temps.values():
            tmp.unlink(missing_ok=True)


def _check_no_overwrite(paths: Sequence[Path], overwrite: bool) -> None:
    existing = [str(p) for p in paths if p.exists()]
    if existing and not overwrite:
        raise FileExistsError(f"refusing to overwrite existing file(s) {existing}; pass overwrite=True (--overwrite)")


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
    :param out_dir: output directory; ``None``: :func:`default_data_dir`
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
    spec = PLAY_DATA[domain_of(env)]
    num_train, num_val = split_sizes(spec.num_episodes if num_episodes is None else num_episodes)
    if num_workers < 1:
        raise ValueError(f"num_workers must be >= 1, got {num_workers}")
    if max_episode_steps < 2:
        raise ValueError(f"max_episode_steps must be >= 2, got {max_episode_steps}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    out = Path(out_dir).expanduser() if out_dir is not None else default_data_dir()
    train_path, val_path = out / spec.train_file_name, out / spec.val_file_name
    _check_no_overwrite([train_path, val_path], overwrite)

    jobs = [EpisodeJob("train", i) for i in range(num_train)] + [EpisodeJob("val", i) for i in range(num_val)]
    splits = {"train": _SplitArrays(num_train, max_episode_steps), "val": _SplitArrays(num_val, max_episode_steps)}
    num_redos = 0
    from tqdm import tqdm

    episodes = _iter_episodes(spec.domain, max_episode_steps, jobs, seed, min(num_workers, len(jobs)))
    with (
        tqdm(total=len(jobs), desc=f"{spec.domain} play", unit="ep", disable=not progress) as bar,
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


# --------------------------------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------------------------------


class OGBenchFileNotFoundError(DatasetError, FileNotFoundError):
    """An OGBench data file is missing; the message says which one and how to generate or place it."""


_OFFICIAL_NAME_RE = re.compile(rf"^(?:{'|'.join(map(re.escape, PLAY_DATA))})-play-v0(?:-val)?\.npz$")


def _missing_file_error(path: Path, parsed: OGBenchId, split: str) -> OGBenchFileNotFoundError:
    spec = PLAY_DATA[parsed.domain]
    target = path.parent
    return OGBenchFileNotFoundError(
        f"OGBench {split} file missing: {path} (needed by {parsed.env_id!r}). Nothing is downloaded. Generate the "
        f"files with\n    python -m sb3_cfp.datasets.ogbench generate --env {spec.domain} --workers 2 --out {target}\n"
        f"or place the official {spec.train_file_name} and {spec.val_file_name} ({OFFICIAL_DATA_URL}/) in {target}. "
        f"The default directory is ${ENV_VAR_DATA_DIR} or {DEFAULT_DATA_DIR}; pass dataset_dir= to use another."
    )


def resolve_dataset_files(parsed: OGBenchId, dataset_dir: str | os.PathLike[str] | None, split: str) -> list[Path]:
    """The file(s) that hold ``split`` of ``parsed``'s domain.

    - ``dataset_dir`` is a ``.npz`` file: that file (train) or its ``-val.npz`` sibling (val).
    - ``dataset_dir`` holds the official ``<domain>-play-v0[-val].npz``: that file.
    - ``dataset_dir`` holds no official-named file but other ``*.npz`` files: a sharded directory (qc's layout, e.g.
      ``cube-quadruple-play-100m-v0/``); all ``*.npz`` not ending in ``-val.npz`` (train) or all ``*-val.npz`` (val),
      in name order.

    :param parsed: the parsed id
    :param dataset_dir: a directory or a ``.npz`` file; ``None``: :func:`default_data_dir`
    :param split: ``"train"`` or ``"val"``
    :raises OGBenchFileNotFoundError: naming the missing file and the command that generates it
    """
    if split not in SPLITS:
        raise DatasetError(f"split must be one of {SPLITS}, got {split!r}")
    location = Path(dataset_dir).expanduser() if dataset_dir is not None else default_data_dir()
    if location.suffix == ".npz":
        path = location if split == "train" else location.with_name(location.name[: -len(".npz")] + "-val.npz")
        if not path.is_file():
            raise _missing_file_error(path, parsed, split)
        return [path]
    spec = PLAY_DATA[parsed.domain]
    official = location / (spec.train_file_name if split == "train" else spec.val_file_name)
    if official.is_file():
        return [official]
    npz_files = sorted(location.glob("*.npz")) if location.is_dir() else []
    if npz_files and not any(_OFFICIAL_NAME_RE.match(f.name) for f in npz_files):
        shards = [f for f in npz_files if f.name.endswith("-val.npz") == (split == "val")]
        if shards:
            return shards
    raise _missing_file_error(official, parsed, split)


def _read_npz_headers(path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Shapes and dtypes of the arrays of a ``.npz`` file, read from the headers only (no decompression)."""
    headers: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    try:
        with zipfile.ZipFile(path) as archive:
            for member in archive.infolist():
                if not member.filename.endswith(".npy"):
                    continue
                with archive.open(member) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                    else:
                        shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
                headers[member.filename[: -len(".npy")]] = (tuple(shape), dtype)
    except (zipfile.BadZipFile, ValueError, OSError) as exc:
        raise DatasetError(f"{path}: not a readable .npz archive (truncated or corrupt?): {exc}") from exc
    return headers


def check_ogbench_file(path: Path, domain: str) -> int:
    """File-level checks of an OGBench 'play' file; return its number of rows.

    Checks the keys the singletask loader needs (``observations``, ``actions``, ``terminals``, ``qpos`` and, for
    puzzle/scene, ``button_states``), their shapes against the domain, their dtypes, and that ``terminals`` is 0/1
    with an episode end on the last row. Values (NaN/inf) are checked after loading.

    :param path: the ``.npz`` file
    :param domain: the domain the file should belong to
    :raises DatasetError: naming the file, the key and the problem
    """
    spec = PLAY_DATA[domain]
    headers = _read_npz_headers(path)
    expected: dict[str, tuple[int, ...]] = {"observations": (spec.obs_dim,), "actions": (5,), "terminals": ()}
    expected["qpos"] = (spec.qpos_dim,)
    if spec.has_button_states:
        expected["button_states"] = (spec.num_buttons,)
    missing = [k for k in expected if k not in headers]
    if missing:
        raise DatasetError(
            f"{path}: missing key(s) {missing} needed for {domain} singletask relabelling (file has {sorted(headers)})"
        )
    if "qvel" in headers:
        expected["qvel"] = (spec.qvel_dim,)
    num_rows = headers["observations"][0][0] if headers["observations"][0] else 0
    for key, tail in expected.items():
        shape, dtype = headers[key]
        if shape != (num_rows, *tail):
            raise DatasetError(
                f"{path}: '{key}' has shape {shape}, expected {(num_rows, *tail)} for {domain} "
                f"({num_rows} rows; observations are {spec.obs_dim}-dimensional for {domain})"
            )
        kinds = {"terminals": "biuf", "button_states": "iu"}.get(key, "f")
        if dtype.kind not in kinds:
            raise DatasetError(f"{path}: '{key}' has dtype {dtype}, expected kind(s) {list(kinds)}")
    if num_rows == 0:
        raise DatasetError(f"{path}: the file holds no rows (a split needs at least one episode)")
    with np.load(path) as archive:
        terminals = archive["terminals"]
    if not np.all((terminals == 0) | (terminals == 1)):
        raise DatasetError(f"{path}: 'terminals' must hold only 0/1 (or bool) values")
    if not terminals[-1]:
        raise DatasetError(f"{path}: 'terminals' is 0 on the last row, so the last episode is incomplete")
    return int(num_rows)


@functools.lru_cache(maxsize=4)
def _relabel_env(ogbench_env_id: str) -> Any:
    """A singletask env, only used by ogbench's ``relabel_dataset`` to read the task's targets (cached)."""
    import gymnasium
    import ogbench.manipspace  # noqa: F401  (registers the ogbench envs)

    return gymnasium.make(ogbench_env_id, disable_env_checker=True)


def _check_finite(path: Path, data: Mapping[str, np.ndarray], keys: Sequence[str]) -> None:
    for key in keys:
        value = data[key]
        if not np.all(np.isfinite(value)):
            first = np.argwhere(~np.isfinite(value))[0]
            raise DatasetError(f"{path}: '{key}' contains NaN or inf (first at index {tuple(first.tolist())})")


def _load_relabelled(path: Path, parsed: OGBenchId) -> dict[str, np.ndarray]:
    """Check one file, load it with ogbench's ``load_dataset`` and relabel it for ``parsed``'s task."""
    from ogbench.relabel_utils import relabel_dataset
    from ogbench.utils import load_dataset as ogbench_load_dataset

    check_ogbench_file(path, parsed.domain)
    data = ogbench_load_dataset(str(path), compact_dataset=False, add_info=True)
    _check_finite(path, data, ("observations", "next_observations", "actions", "qpos"))
    relabel_dataset(parsed.ogbench_env_id, _relabel_env(parsed.ogbench_env_id), data)
    return {k: data[k] for k in ("observations", "actions", "rewards", "next_observations", "terminals", "masks")}


def load_ogbench(
    env_id: str,
    dataset_dir: str | os.PathLike[str] | None = None,
    sparse: bool | None = None,
    action_clip_eps: float | None = 1e-5,
    split: str = "train",
    max_transitions: int | None = None,
) -> OfflineDataset:
    """Load the OGBench 'play' data of a singletask id as an :class:`OfflineDataset`.

    Semantics (``docs/ogbench.md``): one row per transition ``(s_t, a_t, r_t, s_{t+1})``, 1000 per 1001-step
    episode; ``terminals`` = 1 on the last transition of each trajectory; ``rewards`` = (#solved sub-tasks) -
    (#sub-tasks) of s_t and ``masks`` = 1 - (all solved in s_t), both from ogbench's ``relabel_dataset``; optional
    sparse transform; actions clipped to ``±(1 - action_clip_eps)``.

    :param env_id: a singletask id, e.g. ``cube-double-play-singletask-task2-v0`` (``-singletask-v0``: default
        task; ``-play-sparse-``: sparse rewards)
    :param dataset_dir: directory with the official/generated files, a sharded directory, or one ``.npz`` file;
        ``None``: ``$SB3_CFP_OGBENCH_DIR`` or ``~/.ogbench/data``
    :param sparse: sparse rewards (0 on full success, else -1); ``None``: on for ``-sparse`` ids and for scene (as in
        the CFP paper), off otherwise
    :param action_clip_eps: clip actions to ``[-1 + eps, 1 - eps]`` (reference loaders); ``None``: no clipping
    :param split: ``"train"`` or ``"val"``
    :param max_transitions: keep at most this many transitions (read shards in order until reached)
    :raises DatasetError: unknown id, missing file (:class:`OGBenchFileNotFoundError`), or a malformed file
    """
    try:
        parsed = parse_ogbench_id(env_id)
        use_sparse = resolve_sparse(parsed, sparse)
    except ValueError as exc:
        raise DatasetError(str(exc)) from exc
    if max_transitions is not None and max_transitions < 1:
        raise DatasetError(f"max_transitions must be >= 1, got {max_transitions}")
    files = resolve_dataset_files(parsed, dataset_dir, split)
    try:
        import ogbench  # noqa: F401
    except ImportError as exc:
        raise ImportError("loading OGBench data needs the ogbench package: pip install 'sb3-cfp[ogbench]'") from exc

    parts: list[dict[str, np.ndarray]] = []
    total = 0
    for path in files:
        if max_transitions is not None and total >= max_transitions:
            break
        part = _load_relabelled(path, parsed)
        parts.append(part)
        total += len(part["terminals"])
    arrays = {k: np.concatenate([p[k] for p in parts]) if len(parts) > 1 else parts[0][k] for k in parts[0]}
    if max_transitions is not None and total > max_transitions:
        arrays = {k: v[:max_transitions] for k, v in arrays.items()}
    dense_rewards = arrays["rewards"]
    if use_sparse:
        arrays["rewards"] = sparsify_rewards(dense_rewards)
    if action_clip_eps is not None:
        arrays["actions"] = clip_actions(arrays["actions"], action_clip_eps)
    info = {
        "source": "ogbench",
        "env_id": env_id,
        "domain": parsed.domain,
        "task": parsed.resolved_task,
        "ogbench_env_id": parsed.ogbench_env_id,
        "split": split,
        "files": [str(f) for f in files[: len(parts)]],
        "sparse": use_sparse,
        "action_clip_eps": action_clip_eps,
        "reward_timing": "r(s_t): relabelled from the qpos/button_states of s_t",
        "dense_reward_range": (float(dense_rewards.min()), float(dense_rewards.max())),
        "num_success_transitions": int((arrays["masks"] == 0).sum()),
    }
    return OfflineDataset(**arrays, name=env_id, info=info)


# --------------------------------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m sb3_cfp.datasets.ogbench`` argument parser."""
    parser = argparse.ArgumentParser(prog="python -m sb3_cfp.datasets.ogbench", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("generate", help="generate <domain>-play-v0.npz and <domain>-play-v0-val.npz")
    gen.add_argument("--env", required=True, help=f"domain or singletask id ({', '.join(PLAY_DATA)})")
    gen.add_argument("--num-episodes", type=int, default=None, help="train episodes (default: upstream size)")
    gen.add_argument("--max-episode-steps", type=int, default=DEFAULT_MAX_EPISODE_STEPS)
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--workers", type=int, default=1, help="worker processes")
    gen.add_argument("--out", default=None, help=f"output dir (default: ${ENV_VAR_DATA_DIR} or {DEFAULT_DATA_DIR})")
    gen.add_argument("--overwrite", action="store_true", help="replace existing files")
    gen.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point.

    :param argv: arguments (default: ``sys.argv[1:]``)
    :return: the exit status
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        result = generate_play_dataset(
            args.env,
            out_dir=args.out,
            num_episodes=args.num_episodes,
            max_episode_steps=args.max_episode_steps,
            seed=args.seed,
            num_workers=args.workers,
            overwrite=args.overwrite,
            progress=not args.no_progress,
        )
    except (ValueError, FileExistsError) as exc:
        parser.error(str(exc))
    print(
        f"wrote {result.train_path} ({result.num_train_episodes} episodes) and {result.val_path} "
        f"({result.num_val_episodes} episodes): {result.num_steps} steps, {result.num_redos} redos, "
        f"{result.seconds:.1f} s ({result.num_steps / result.seconds:.0f} steps/s)"
    )
    return 0


if __name__ == "__main__":
    # Re-import under the package name so that spawned workers unpickle functions of the same module.
    from sb3_cfp.datasets.ogbench import main as _main

    sys.exit(_main())
