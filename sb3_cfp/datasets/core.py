"""The one record every dataset loader returns, and the validation that lives once.

Loaders in :mod:`sb3_cfp.datasets` (OGBench, Robomimic, Minari, ...) read their source format and return an
:class:`OfflineDataset`. The replay buffer (:meth:`sb3_cfp.common.buffers.ChunkReplayBuffer.prefill`) consumes it.
This module depends on numpy only: no torch, no SB3.

Semantics of the fields (one row per transition ``(s_t, a_t, r_t, s_{t+1})``, trajectories stored contiguously):

``observations`` (N, obs_dim) float32
    s_t.
``actions`` (N, act_dim) float32
    a_t, in the env's action space (OGBench and Robomimic: already in [-1, 1]).
``rewards`` (N,) float32
    r_t.
``next_observations`` (N, obs_dim) float32
    s_{t+1}.
``terminals`` (N,) float32 in {0, 1}
    1 on the last transition of a trajectory (true termination *or* truncation). It only decides where action
    chunks stop being ``valid``; it never cuts the bootstrap by itself.
``masks`` (N,) float32 in {0, 1}
    Bootstrap mask: 0 when the value of s_{t+1} must not be bootstrapped (a true terminal, or an OGBench success
    state), else 1. OGBench play data continue after a success, so ``terminals != 1 - masks`` in general.

The last row is always an episode end: :func:`validate_dataset` sets ``terminals[-1] = 1`` so that no action chunk
runs from the offline data into whatever is stored after it.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import numpy as np

ARRAY_FIELDS: tuple[str, ...] = (
    "observations",
    "actions",
    "rewards",
    "next_observations",
    "terminals",
    "masks",
)


class DatasetError(ValueError):
    """Raised when an offline dataset is malformed (missing key, wrong shape/dtype, non-finite values, ...)."""


@dataclasses.dataclass
class OfflineDataset:
    """A validated offline dataset of single-step transitions.

    :param observations: s_t, shape (N, obs_dim)
    :param actions: a_t, shape (N, act_dim)
    :param rewards: r_t, shape (N,)
    :param next_observations: s_{t+1}, shape (N, obs_dim)
    :param terminals: 1 on the last transition of each trajectory (termination or truncation), shape (N,)
    :param masks: bootstrap mask (0: do not bootstrap from s_{t+1}), shape (N,)
    :param name: a human-readable name (e.g. the env id or the file it came from), used in error messages
    :param info: free-form metadata of the source (generator seed, file path, reward transform, ...)
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_observations: np.ndarray
    terminals: np.ndarray
    masks: np.ndarray
    name: str = "dataset"
    info: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        validate_dataset(self)

    def __len__(self) -> int:
        return int(self.observations.shape[0])

    @property
    def obs_dim(self) -> int:
        return int(self.observations.shape[1])

    @property
    def action_dim(self) -> int:
        return int(self.actions.shape[1])

    @property
    def num_episodes(self) -> int:
        """Number of trajectories (rows with ``terminals == 1``)."""
        return int(self.terminals.sum())

    @classmethod
    def from_dict(cls, data: dict[str, np.ndarray], name: str = "dataset", **info: Any) -> OfflineDataset:
        """Build a dataset from a dict with the :data:`ARRAY_FIELDS` keys.

        Every field is required, ``masks`` included: the bootstrap semantics are the loader's decision, never
        guessed here.

        :param data: mapping of field name to array
        :param name: name used in error messages
        :param info: metadata stored in :attr:`info`
        """
        missing = [k for k in ARRAY_FIELDS if k not in data]
        if missing:
            raise DatasetError(
                f"{name}: missing required key(s) {missing}; an offline dataset needs {list(ARRAY_FIELDS)} "
                f"(got {sorted(data)})"
            )
        return cls(**{k: np.asarray(data[k]) for k in ARRAY_FIELDS}, name=name, info=dict(info))

    def to_dict(self) -> dict[str, np.ndarray]:
        """The arrays as a plain dict (no copy)."""
        return {k: getattr(self, k) for k in ARRAY_FIELDS}

    def save_npz(self, path: str | os.PathLike[str]) -> None:
        """Write the arrays to an ``.npz`` file that :func:`load_npz` (and ``load_dataset(path)``) reads back.

        :param path: output file
        """
        np.savez_compressed(path, **self.to_dict())

    def subset(self, num_transitions: int) -> OfflineDataset:
        """The first ``num_transitions`` rows (the last kept row becomes an episode end).

        :param num_transitions: number of rows to keep, ``0 < num_transitions <= len(self)``
        """
        if not 0 < num_transitions <= len(self):
            raise DatasetError(f"{self.name}: cannot take {num_transitions} of {len(self)} transitions")
        arrays = {k: v[:num_transitions].copy() for k, v in self.to_dict().items()}
        return OfflineDataset(**arrays, name=self.name, info=dict(self.info))


def _as_float32(name: str, field: str, value: np.ndarray) -> np.ndarray:
    if not isinstance(value, np.ndarray):
        value = np.asarray(value)
    if value.dtype == np.float32:
        return value
    if value.dtype.kind in "fiub":
        return value.astype(np.float32)
    raise DatasetError(f"{name}: field '{field}' has dtype {value.dtype}, expected a numeric (float) array")


def validate_dataset(dataset: OfflineDataset) -> None:
    """Check shapes, dtypes, finiteness and flag values of ``dataset`` in place.

    Numeric arrays are cast to float32; ``terminals[-1]`` is forced to 1.

    :param dataset: the dataset to validate
    :raises DatasetError: naming the field and the problem
    """
    name = dataset.name
    for field in ARRAY_FIELDS:
        setattr(dataset, field, _as_float32(name, field, getattr(dataset, field)))
    obs, act = dataset.observations, dataset.actions
    if obs.ndim != 2:
        raise DatasetError(f"{name}: 'observations' must have shape (N, obs_dim), got {obs.shape}")
    if act.ndim != 2:
        raise DatasetError(f"{name}: 'actions' must have shape (N, act_dim), got {act.shape}")
    n = obs.shape[0]
    if n == 0:
        raise DatasetError(f"{name}: the dataset is empty")
    expected = {
        "actions": (n, act.shape[1]),
        "next_observations": obs.shape,
        "rewards": (n,),
        "terminals": (n,),
        "masks": (n,),
    }
    for field, shape in expected.items():
        got = getattr(dataset, field).shape
        if got != shape:
            raise DatasetError(f"{name}: '{field}' has shape {got}, expected {shape} (N={n} transitions)")
    for field in ARRAY_FIELDS:
        value = getattr(dataset, field)
        if not np.all(np.isfinite(value)):
            bad = np.argwhere(~np.isfinite(value))[0]
            raise DatasetError(f"{name}: '{field}' contains NaN or inf (first at index {tuple(bad.tolist())})")
    for field in ("terminals", "masks"):
        value = getattr(dataset, field)
        if not np.all((value == 0.0) | (value == 1.0)):
            raise DatasetError(f"{name}: '{field}' must hold only 0/1 values, got {np.unique(value)[:10]}")
    if dataset.terminals[-1] != 1.0:
        dataset.terminals = dataset.terminals.copy()
        dataset.terminals[-1] = 1.0


def check_spaces(dataset: OfflineDataset, observation_space: Any, action_space: Any) -> None:
    """Check that ``dataset`` fits an environment's spaces (flat Box observations and actions).

    Actions outside the action space bounds are an error too (the buffer stores actions in [-1, 1]).

    :param dataset: the dataset
    :param observation_space: the env's observation space (a ``gymnasium.spaces.Box``)
    :param action_space: the env's action space (a ``gymnasium.spaces.Box``)
    :raises DatasetError: on a dimension or bound mismatch
    """
    obs_shape = tuple(getattr(observation_space, "shape", ()) or ())
    act_shape = tuple(getattr(action_space, "shape", ()) or ())
    if obs_shape != (dataset.obs_dim,):
        raise DatasetError(
            f"{dataset.name}: observation dim {dataset.obs_dim} does not match the env observation space {obs_shape}"
        )
    if act_shape != (dataset.action_dim,):
        raise DatasetError(
            f"{dataset.name}: action dim {dataset.action_dim} does not match the env action space {act_shape}"
        )
    low, high = np.asarray(action_space.low), np.asarray(action_space.high)
    if np.any(dataset.actions < low - 1e-6) or np.any(dataset.actions > high + 1e-6):
        raise DatasetError(
            f"{dataset.name}: actions lie outside the env action bounds "
            f"[{low.min():.3g}, {high.max():.3g}] (data range [{dataset.actions.min():.3g}, "
            f"{dataset.actions.max():.3g}])"
        )


def clip_actions(actions: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    """Clip dataset actions to ``[-1 + eps, 1 - eps]`` as the reference loaders do.

    Reference: ``ColinQiyangLi/qc@envs/env_utils.py``.

    :param actions: actions in [-1, 1]
    :param eps: margin
    """
    return np.clip(actions, -1.0 + eps, 1.0 - eps).astype(np.float32)


def sparsify_rewards(rewards: np.ndarray) -> np.ndarray:
    """The sparse-reward transform used for Scene in the paper: 0 when every sub-task is solved, else -1.

    :param rewards: dense rewards ``r <= 0`` (OGBench singletask: -(number of unsolved sub-tasks))
    """
    if np.any(rewards > 0):
        raise DatasetError("sparse transform expects non-positive rewards (OGBench singletask convention)")
    return -(rewards != 0).astype(np.float32)


def load_npz(path: str | os.PathLike[str], name: str | None = None) -> OfflineDataset:
    """Read an ``.npz`` file holding the :data:`ARRAY_FIELDS` arrays (as written by :meth:`OfflineDataset.save_npz`).

    :param path: the file
    :param name: dataset name (default: the file name)
    :raises DatasetError: when a field is missing or malformed
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise DatasetError(f"dataset file {path!r} does not exist")
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    return OfflineDataset.from_dict(arrays, name=name or os.path.basename(path), path=path)
