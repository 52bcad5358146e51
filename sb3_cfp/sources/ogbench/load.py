"""OGBench 'play' files (official or generated) -> :class:`~sb3_cfp.datasets.core.OfflineDataset` for a singletask id.

:func:`load_ogbench` reads ``<domain>-play-v0.npz`` / ``<domain>-play-v0-val.npz`` (or a directory of ``*.npz``
shards, e.g. ``cube-quadruple-play-100m-v0``), relabels rewards and masks with ogbench's own ``relabel_dataset`` for
the task of the env id, and returns an :class:`~sb3_cfp.datasets.core.OfflineDataset`. It never downloads anything.
See ``docs/ogbench.md``. ogbench is imported only when data are loaded.
"""

from __future__ import annotations

import functools
import os
import re
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_cfp.datasets.core import DatasetError, OfflineDataset, clip_actions, sparsify_rewards
from sb3_cfp.sources.data_dir import relative_path_note
from sb3_cfp.sources.ogbench.facts import (
    CUBE_DOMAINS,
    DATA_DIR,
    DOMAINS,
    OFFICIAL_DATA_URL,
    SPLITS,
    OGBenchId,
    parse_ogbench_id,
    resolve_sparse,
)


class OGBenchFileNotFoundError(DatasetError, FileNotFoundError):
    """An OGBench data file is missing; the message says which one and how to generate or place it."""


_OFFICIAL_NAME_RE = re.compile(rf"^(?:{'|'.join(map(re.escape, DOMAINS))})-play-v0(?:-val)?\.npz$")


def _missing_file_error(path: Path, parsed: OGBenchId, split: str) -> OGBenchFileNotFoundError:
    spec = parsed.spec
    target = path.parent
    # a cube folder may be meant for either generator's files (both use the official names): name both
    demos = (
        f"or task-directed demonstrations (the files a grid's comment names with `demos`) with\n    python -m "
        f"sb3_cfp.sources.ogbench demos --env {parsed.env_id} --num-episodes <N> --noise 0.1 --seed 0 --out {target}\n"
        if parsed.domain in CUBE_DOMAINS
        else ""
    )
    return OGBenchFileNotFoundError(
        f"OGBench {split} file missing: {path}{relative_path_note(path)} (needed by {parsed.env_id!r}). Nothing is "
        "downloaded. Generate play data with\n"
        f"    python -m sb3_cfp.sources.ogbench generate --env {spec.name} --workers 2 --out {target}\n{demos}"
        f"or place the official {spec.train_file_name} and {spec.val_file_name} ({OFFICIAL_DATA_URL}/) in {target}. "
        f"The default directory is {DATA_DIR.describe()}; pass dataset_dir= to use another."
    )


def resolve_dataset_files(parsed: OGBenchId, dataset_dir: str | os.PathLike[str] | None, split: str) -> list[Path]:
    """The file(s) that hold ``split`` of ``parsed``'s domain.

    - ``dataset_dir`` is a ``.npz`` file: that file (train) or its ``-val.npz`` sibling (val).
    - ``dataset_dir`` holds the official ``<domain>-play-v0[-val].npz``: that file.
    - ``dataset_dir`` holds no official-named file but other ``*.npz`` files: a sharded directory (qc's layout, e.g.
      ``cube-quadruple-play-100m-v0/``); all ``*.npz`` not ending in ``-val.npz`` (train) or all ``*-val.npz`` (val),
      in name order.

    :param parsed: the parsed id
    :param dataset_dir: a directory or a ``.npz`` file; ``None``: :data:`~sb3_cfp.sources.ogbench.facts.DATA_DIR`
    :param split: ``"train"`` or ``"val"``
    :raises OGBenchFileNotFoundError: naming the missing file and the command that generates it
    """
    if split not in SPLITS:
        raise DatasetError(f"split must be one of {SPLITS}, got {split!r}")
    location = DATA_DIR.resolve(dataset_dir)
    if location.suffix == ".npz":
        path = location if split == "train" else location.with_name(location.name[: -len(".npz")] + "-val.npz")
        if not path.is_file():
            raise _missing_file_error(path, parsed, split)
        return [path]
    spec = parsed.spec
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
    spec = DOMAINS[domain]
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
    from sb3_cfp.sources.ogbench.env import make_ogbench_base_env

    return make_ogbench_base_env(ogbench_env_id, disable_env_checker=True)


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


def count_shards(env_id: str, dataset_dir: str | os.PathLike[str] | None = None, split: str = "train", **_: Any) -> int:
    """The number of files (shards) that hold ``split`` of ``env_id``'s data: 1 for the standard files.

    :param env_id: a singletask id
    :param dataset_dir: as for :func:`load_ogbench`
    :param split: ``"train"`` or ``"val"``
    """
    try:
        parsed = parse_ogbench_id(env_id)
    except ValueError as exc:
        raise DatasetError(str(exc)) from exc
    return len(resolve_dataset_files(parsed, dataset_dir, split))


def load_ogbench(
    env_id: str,
    dataset_dir: str | os.PathLike[str] | None = None,
    sparse: bool | None = None,
    action_clip_eps: float | None = 1e-5,
    split: str = "train",
    max_transitions: int | None = None,
    shard: int | None = None,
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
    :param shard: read only this shard (0-based, in name order) of a sharded directory (:func:`count_shards`)
    :raises DatasetError: unknown id, missing file (:class:`OGBenchFileNotFoundError`), a malformed file, or a
        shard index out of range
    """
    try:
        parsed = parse_ogbench_id(env_id)
        use_sparse = resolve_sparse(parsed, sparse)
    except ValueError as exc:
        raise DatasetError(str(exc)) from exc
    if max_transitions is not None and max_transitions < 1:
        raise DatasetError(f"max_transitions must be >= 1, got {max_transitions}")
    files = resolve_dataset_files(parsed, dataset_dir, split)
    if shard is not None:
        if not 0 <= shard < len(files):
            raise DatasetError(f"{env_id}: shard {shard} requested, but the data hold {len(files)} shard(s)")
        files = [files[shard]]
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
        "shard": shard,
        "files": [str(f) for f in files[: len(parts)]],
        "sparse": use_sparse,
        "action_clip_eps": action_clip_eps,
        "reward_timing": "r(s_t): relabelled from the qpos/button_states of s_t",
        "dense_reward_range": (float(dense_rewards.min()), float(dense_rewards.max())),
        "num_success_transitions": int((arrays["masks"] == 0).sum()),
    }
    return OfflineDataset(**arrays, name=env_id, info=info)
