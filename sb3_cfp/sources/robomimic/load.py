"""Robomimic low-dim hdf5 files (official MH/PH files or scripted demos in the same layout) -> :class:`OfflineDataset`.

Reads, with h5py only (no ``robomimic`` package), the layout of robomimic's ``dataset_states_to_obs.py``:
``data/demo_N/{actions, rewards, dones, obs/<key>, next_obs/<key>}``, demos in integer order of ``N``, optionally
restricted to a filter key ``mask/<key>``. The transform is the reference code's (QC ``envs/robomimic_utils.py`` and
``main.py``):

- ``observations`` / ``next_observations``: concatenation of ``obs/<key>`` / ``next_obs/<key>`` for ``obs_keys``
  (default ``robot0_eef_pos``, ``robot0_eef_quat``, ``robot0_gripper_qpos``, ``object``: Lift 19-d, Can/Square
  23-d), float32, not normalised;
- ``actions``: as stored, clipped to ``[-1 + eps, 1 - eps]`` (``action_clip_eps=1e-5``);
- ``rewards``: as stored plus ``reward_shift`` (-1: 0 on success states, -1 elsewhere, as online);
- ``masks = 1 - dones``: no bootstrap from a state robomimic marks done (with ``done_mode 2``, as in MH: a success
  state, or the last step of a demo);
- ``terminals = dones``, and also 1 on the last step of every demo, so action chunks never run from one demo into
  the next. With ``done_mode 2`` files this is exactly ``terminals = dones`` (QC). A success state in the middle of a
  demo therefore also ends a chunk, as in the reference code.

Names: ``<task>-<type>-low_dim`` (e.g. ``lift-mh-low_dim``) maps to
``<root>/<task>/<type>/low_dim_v15.hdf5`` (``mg``: ``low_dim_sparse_v15.hdf5``), where ``<root>`` is ``dataset_dir``,
else ``$SB3_CFP_ROBOMIMIC_DIR``, else ``~/.robomimic`` (QC's location). Anything ending in ``.hdf5``/``.h5`` is a
file path. Files marked ``data.attrs["sb3_cfp_source"] == "scripted"`` (see
:mod:`sb3_cfp.sources.robomimic.generate`) load only by path, never under an MH/PH/MG name.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_cfp.datasets.core import DatasetError, OfflineDataset, clip_actions
from sb3_cfp.sources.data_dir import relative_path_note
from sb3_cfp.sources.robomimic.facts import (
    DATA_DIR,
    DEFAULT_OBS_KEYS,
    SCRIPTED_GENERATE_COMMAND,
    SCRIPTED_SOURCE,
    SOURCE_ATTR,
    dataset_file_name,
    parse_robomimic_name,
    robomimic_path,
)

_DEMO_RE = re.compile(r"^demo_(\d+)$")


def _missing_file_message(name: str, path: str) -> str:
    task, dataset_type = parse_robomimic_name(name)
    filename = dataset_file_name(dataset_type)
    return (
        f"robomimic dataset {name!r} not found at {path!r}{relative_path_note(path)}. Put the official file there "
        "(robomimic v1.5 datasets: "
        f"HuggingFace Hub dataset 'amandlek/robomimic', file 'v1.5/{task}/{dataset_type}/{filename}'), or set "
        f"dataset_dir=... / ${DATA_DIR.env_var} to the directory holding '{task}/{dataset_type}/{filename}'. "
        f"Without network access, generate scripted demos (synthetic, not MH) with '{SCRIPTED_GENERATE_COMMAND}' "
        "and load that file by its path."
    )


def _decode(value: Any) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray) and value.shape == ():
        return _decode(value.item())
    return str(value)


def _parse_env_args(env_args: str | None, path: str) -> dict[str, Any] | None:
    if env_args is None:
        return None
    try:
        return json.loads(env_args)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{path}: data.attrs['env_args'] is not valid JSON ({exc})") from exc


def _demo_names(data: Any, path: str) -> list[str]:
    names = [k for k in data.keys() if _DEMO_RE.match(k)]
    if not names:
        raise DatasetError(f"{path}: the 'data' group holds no 'demo_N' groups (keys: {sorted(data.keys())[:20]})")
    return sorted(names, key=lambda k: int(k[len("demo_") :]))


def _filtered_demos(f: Any, names: list[str], filter_key: str, path: str) -> list[str]:
    if "mask" not in f:
        raise DatasetError(f"{path}: filter_key={filter_key!r} given but the file has no 'mask' group")
    if filter_key not in f["mask"]:
        raise DatasetError(
            f"{path}: no filter key 'mask/{filter_key}'; available filter keys: {sorted(f['mask'].keys())}"
        )
    wanted = {_decode(x) for x in np.asarray(f["mask"][filter_key][()]).reshape(-1)}
    unknown = sorted(wanted - set(names))
    if unknown:
        raise DatasetError(f"{path}: 'mask/{filter_key}' names demos that do not exist: {unknown[:10]}")
    selected = [n for n in names if n in wanted]
    if not selected:
        raise DatasetError(f"{path}: 'mask/{filter_key}' selects no demos")
    return selected


def _read_obs(demo: Any, group: str, obs_keys: Sequence[str], length: int, where: str) -> np.ndarray:
    if group not in demo:
        raise DatasetError(f"{where}: missing group '{group}' (keys: {sorted(demo.keys())})")
    obs_group = demo[group]
    parts = []
    for key in obs_keys:
        if key not in obs_group:
            raise DatasetError(
                f"{where}: missing observation key '{group}/{key}'; available keys: {sorted(obs_group.keys())}"
            )
        value = np.asarray(obs_group[key][()], dtype=np.float32)
        if value.ndim == 0 or value.shape[0] != length:
            raise DatasetError(
                f"{where}: '{group}/{key}' has shape {value.shape}, expected {length} rows (the length of 'actions')"
            )
        parts.append(value.reshape(length, -1))
    return np.concatenate(parts, axis=1)


def _read_vector(demo: Any, field: str, length: int, where: str) -> np.ndarray:
    if field not in demo:
        raise DatasetError(f"{where}: missing dataset '{field}' (keys: {sorted(demo.keys())})")
    value = np.asarray(demo[field][()], dtype=np.float32)
    if value.ndim == 2 and value.shape[1] == 1:
        value = value[:, 0]
    if value.shape != (length,):
        raise DatasetError(f"{where}: '{field}' has shape {value.shape}, expected ({length},) like 'actions'")
    return value


def load_robomimic(
    name_or_path: str | os.PathLike[str],
    dataset_dir: str | os.PathLike[str] | None = None,
    filter_key: str | None = None,
    reward_shift: float = -1.0,
    action_clip_eps: float | None = 1e-5,
    obs_keys: Sequence[str] = DEFAULT_OBS_KEYS,
) -> OfflineDataset:
    """Load a robomimic low-dim hdf5 file as single-step transitions (see the module docstring for the semantics).

    :param name_or_path: ``<task>-<type>-low_dim`` (e.g. ``lift-mh-low_dim``) or a path to an ``.hdf5`` file
    :param dataset_dir: root directory names resolve under (default :data:`~sb3_cfp.sources.robomimic.facts.DATA_DIR`)
    :param filter_key: keep only the demos listed in ``mask/<filter_key>`` (e.g. ``train``, ``better``)
    :param reward_shift: added to the stored rewards (-1 as the reference code)
    :param action_clip_eps: clip actions to ``[-1 + eps, 1 - eps]``; ``None`` keeps them as stored (they must still
        lie in [-1, 1])
    :param obs_keys: observation keys, concatenated in this order
    :raises DatasetError: for a missing file, group, dataset or key, inconsistent lengths, or scripted data loaded
        under an official name
    """
    import h5py

    raw = os.fspath(name_or_path)
    if raw.endswith((".hdf5", ".h5")):
        path, official_name = os.path.expanduser(raw), None
        if not os.path.isfile(path):
            raise DatasetError(
                f"robomimic dataset file {path!r} does not exist{relative_path_note(path)}. Official files: "
                "HuggingFace Hub dataset "
                "'amandlek/robomimic' (v1.5/<task>/<type>/low_dim_v15.hdf5); scripted demos (synthetic, not MH): "
                f"'{SCRIPTED_GENERATE_COMMAND.replace('data/lift_scripted.hdf5', raw)}'"
            )
    else:
        path, official_name = os.fspath(robomimic_path(raw, dataset_dir)), raw
        if not os.path.isfile(path):
            raise DatasetError(_missing_file_message(raw, path))
    if not obs_keys:
        raise DatasetError("obs_keys must name at least one observation key")
    obs_keys = tuple(obs_keys)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise DatasetError(f"{path}: cannot be opened as an hdf5 file ({exc})") from exc
    with f:
        if "data" not in f:
            raise DatasetError(f"{path}: no 'data' group (top-level keys: {sorted(f.keys())}); not a robomimic file")
        data = f["data"]
        source = _decode(data.attrs.get(SOURCE_ATTR, "robomimic"))
        if official_name is not None and source == SCRIPTED_SOURCE:
            raise DatasetError(
                f"{path} holds scripted demos (data.attrs['{SOURCE_ATTR}'] == '{SCRIPTED_SOURCE}'), not the official "
                f"{official_name!r} data; load it by its file path so it is labelled as scripted"
            )
        env_meta = _parse_env_args(_decode(data.attrs["env_args"]) if "env_args" in data.attrs else None, path)
        names = _demo_names(data, path)
        if filter_key is not None:
            names = _filtered_demos(f, names, filter_key, path)
        arrays: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "next_obs", "actions", "rewards", "dones")}
        ends: list[np.ndarray] = []
        lengths: list[int] = []
        action_dim: int | None = None
        for demo_name in names:
            where = f"{path}: data/{demo_name}"
            demo = data[demo_name]
            if "actions" not in demo:
                raise DatasetError(f"{where}: missing dataset 'actions' (keys: {sorted(demo.keys())})")
            actions = np.asarray(demo["actions"][()], dtype=np.float32)
            if actions.ndim != 2 or actions.shape[0] == 0:
                raise DatasetError(f"{where}: 'actions' has shape {actions.shape}, expected (T, action_dim), T > 0")
            if action_dim is None:
                action_dim = actions.shape[1]
            elif actions.shape[1] != action_dim:
                raise DatasetError(f"{where}: action dim {actions.shape[1]} differs from the first demo's {action_dim}")
            length = actions.shape[0]
            if "num_samples" in demo.attrs and int(demo.attrs["num_samples"]) != length:
                raise DatasetError(
                    f"{where}: attribute num_samples={int(demo.attrs['num_samples'])} but 'actions' has {length} rows"
                )
            arrays["actions"].append(actions)
            arrays["rewards"].append(_read_vector(demo, "rewards", length, where))
            arrays["dones"].append(_read_vector(demo, "dones", length, where))
            arrays["obs"].append(_read_obs(demo, "obs", obs_keys, length, where))
            arrays["next_obs"].append(_read_obs(demo, "next_obs", obs_keys, length, where))
            end = np.zeros(length, dtype=np.float32)
            end[-1] = 1.0
            ends.append(end)
            lengths.append(length)
        obs_dims = {a.shape[1] for a in arrays["obs"]}
        if len(obs_dims) != 1:
            raise DatasetError(f"{path}: observation dims differ between demos: {sorted(obs_dims)}")
    actions = np.concatenate(arrays["actions"])
    if np.any(np.abs(actions) > 1.0 + 1e-6):
        raise DatasetError(f"{path}: actions lie outside [-1, 1] (range [{actions.min():.4g}, {actions.max():.4g}])")
    if action_clip_eps is not None:
        actions = clip_actions(actions, action_clip_eps)
    dones = np.concatenate(arrays["dones"])
    if not np.all((dones == 0.0) | (dones == 1.0)):
        raise DatasetError(f"{path}: 'dones' must hold only 0/1 values, got {np.unique(dones)[:10]}")
    info: dict[str, Any] = {
        "source": source,
        "path": path,
        "name": official_name,
        "filter_key": filter_key,
        "obs_keys": list(obs_keys),
        "reward_shift": float(reward_shift),
        "action_clip_eps": action_clip_eps,
        "demos": names,
        "demo_lengths": lengths,
        "env_args": env_meta,
    }
    label = official_name if official_name is not None else os.path.basename(path)
    if source == SCRIPTED_SOURCE:
        label = f"{label} (scripted)"
    return OfflineDataset(
        observations=np.concatenate(arrays["obs"]),
        actions=actions,
        rewards=np.concatenate(arrays["rewards"]) + np.float32(reward_shift),
        next_observations=np.concatenate(arrays["next_obs"]),
        terminals=np.maximum(dones, np.concatenate(ends)),
        masks=1.0 - dones,
        name=label,
        info=info,
    )
