"""Local Minari datasets (hdf5 backend) -> :class:`~sb3_cfp.datasets.core.OfflineDataset`; never downloads.

A Minari dataset ``<namespace>/<name>-v<N>`` lives in ``<root>/<namespace>/<name>-v<N>/data/`` (``main_data.hdf5`` and
``metadata.json``), where ``<root>`` is ``dataset_dir``, else ``$MINARI_DATASETS_PATH``, else
``~/.minari/datasets`` (Minari's own default). A dataset that is not there is an error listing the local datasets:
this loader never contacts the remote (with no network, Minari's download retries for about 45 s before failing).
Fetch official datasets beforehand with ``minari download <id>`` on a machine with network access and copy the
directory into ``<root>``.

Transitions (episode of T steps -> T rows):

- ``observations`` / ``next_observations``: the episode's T+1 observations, flattened exactly like
  ``gymnasium.wrappers.FlattenObservation`` (``gymnasium.spaces.flatten``): a ``Dict`` observation is the
  concatenation of its entries in the order of the dataset's ``Dict`` space, which gymnasium sorts by key (PointMaze:
  ``achieved_goal`` (2), ``desired_goal`` (2), ``observation`` (4)); nested ``Dict``/``Tuple`` spaces recurse. Rows
  0..T-1 are s_t, rows 1..T are s_{t+1};
- ``actions``: as stored, clipped to ``[low + eps, high - eps]`` of the action space (``action_clip_eps=1e-5``, as the
  reference loaders); ``rewards``: as stored plus ``reward_shift`` (default 0);
- ``terminals``: 1 on the last step of every episode (``terminated`` or ``truncated``, or the end of a partial
  episode); ``masks = 1 - terminated``: truncation (a time limit) keeps the bootstrap.

The env is checked when the dataset records one: ``dataset.recover_environment()`` must have the same observation
structure and the same action space shape/bounds (``check_env=True``). Use
:func:`sb3_cfp.sources.minari.env.make_minari_env` for the matching flattened env.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from sb3_cfp.datasets.core import DatasetError, OfflineDataset, check_spaces
from sb3_cfp.sources.minari.facts import DATA_DIR, PREFIX, resolve_minari_dataset

ARRAY_ORDER: tuple[str, ...] = ("observations", "next_observations", "actions", "rewards", "terminals", "masks")


def write_minari_dataset(
    dataset_id: str,
    episodes: Sequence[Any],
    env: Any,
    dataset_dir: str | os.PathLike[str] | None = None,
    **metadata: Any,
) -> Any:
    """Create a local Minari dataset (hdf5 backend) from ``minari.data_collector.EpisodeBuffer`` objects.

    This is ``minari.create_dataset_from_buffers(..., data_format="hdf5")`` with an explicit root: Minari reads the
    root from ``$MINARI_DATASETS_PATH``, so the variable is set to ``dataset_dir`` while the dataset is written and
    restored afterwards (not thread-safe). No jax is needed (unlike ``minari.DataCollector``).

    :param dataset_id: ``namespace/name-vN``; must not exist yet
    :param episodes: the episode buffers (observations with T+1 entries, actions/rewards/flags with T)
    :param env: the env (or env id / spec) that generated the data; recorded so the env can be recovered
    :param dataset_dir: local root (default ``$MINARI_DATASETS_PATH`` or ``~/.minari/datasets``)
    :param metadata: further keyword arguments of ``minari.create_dataset_from_buffers`` (``algorithm_name``,
        ``author``, ``description``, ``eval_env``, ...)
    :return: the new ``minari.MinariDataset``
    """
    import minari

    if not episodes:
        raise DatasetError(f"{dataset_id}: no episodes to write")
    root = os.path.abspath(DATA_DIR.resolve(dataset_dir))  # Minari joins a relative root onto itself
    previous = os.environ.get(DATA_DIR.env_var)
    os.environ[DATA_DIR.env_var] = root
    try:
        return minari.create_dataset_from_buffers(dataset_id, list(episodes), env=env, data_format="hdf5", **metadata)
    finally:
        if previous is None:
            del os.environ[DATA_DIR.env_var]
        else:
            os.environ[DATA_DIR.env_var] = previous


def _flatten(space: Any, value: Any, length: int, where: str) -> np.ndarray:
    """Flatten a batch of ``length`` observations like ``gymnasium.spaces.flatten`` (Dict in space order)."""
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        if not isinstance(value, Mapping):
            raise DatasetError(f"{where}: expected a dict of arrays for a Dict space, got {type(value).__name__}")
        missing = [k for k in space.spaces if k not in value]
        if missing:
            raise DatasetError(
                f"{where}: missing observation key(s) {missing}; the file holds {sorted(value)} and the "
                f"observation space expects {list(space.spaces)}"
            )
        return np.concatenate(
            [_flatten(sub, value[k], length, f"{where}/{k}") for k, sub in space.spaces.items()], axis=1
        )
    if isinstance(space, spaces.Tuple):
        if not isinstance(value, (tuple, list)) or len(value) != len(space.spaces):
            raise DatasetError(f"{where}: expected a tuple of {len(space.spaces)} entries for a Tuple space")
        return np.concatenate(
            [_flatten(sub, v, length, f"{where}[{i}]") for i, (sub, v) in enumerate(zip(space.spaces, value))], axis=1
        )
    if isinstance(space, spaces.Box):
        array = np.asarray(value)
        if array.shape != (length, *space.shape):
            raise DatasetError(
                f"{where}: array of shape {array.shape}, expected {(length, *space.shape)} "
                f"(the space's shape {space.shape}, {length} rows)"
            )
        return array.reshape(length, -1).astype(np.float32)
    raise DatasetError(f"{where}: unsupported space {space}; only Box, Dict and Tuple observations can be flattened")


def _signature(space: Any) -> Any:
    from gymnasium import spaces

    if isinstance(space, spaces.Dict):
        return ("Dict", tuple((k, _signature(s)) for k, s in space.spaces.items()))
    if isinstance(space, spaces.Tuple):
        return ("Tuple", tuple(_signature(s) for s in space.spaces))
    if isinstance(space, spaces.Box):
        return ("Box", tuple(space.shape))
    return (type(space).__name__, getattr(space, "shape", None))


def _hdf5_keys(data_path: str, episode_id: int) -> list[str] | None:
    import h5py

    path = os.path.join(data_path, "main_data.hdf5")
    if not os.path.isfile(path):
        return None
    with h5py.File(path, "r") as f:
        group = f.get(f"episode_{episode_id}/observations")
        return sorted(group.keys()) if isinstance(group, h5py.Group) else None


def load_minari(
    dataset_id: str,
    dataset_dir: str | os.PathLike[str] | None = None,
    reward_shift: float = 0.0,
    action_clip_eps: float | None = 1e-5,
    check_env: bool = True,
) -> OfflineDataset:
    """Load a local Minari dataset as single-step transitions (see the module docstring for the semantics).

    :param dataset_id: the Minari id (``namespace/name-vN``; without ``-vN`` the highest local version), with or
        without the ``minari:`` prefix of :func:`~sb3_cfp.datasets.load_dataset` names
    :param dataset_dir: local root (default ``$MINARI_DATASETS_PATH`` or ``~/.minari/datasets``)
    :param reward_shift: added to the stored rewards
    :param action_clip_eps: clip actions to ``[low + eps, high - eps]``; ``None`` keeps them as stored
    :param check_env: when the dataset records an env, recover it and check that its spaces match the data
    :raises DatasetError: when the dataset is not local, a key or field is missing, shapes disagree with the spaces,
        flags are inconsistent, or the recorded env does not match
    """
    import minari
    from gymnasium import spaces

    resolved, data_path = resolve_minari_dataset(dataset_id.removeprefix(PREFIX), dataset_dir)
    try:
        mds = minari.MinariDataset(data_path)
    except Exception as exc:  # minari raises ValueError/KeyError/AssertionError on malformed metadata
        raise DatasetError(f"Minari dataset {resolved!r} at {data_path!r} cannot be opened: {exc!r}") from exc
    obs_space, act_space = mds.observation_space, mds.action_space
    if not isinstance(act_space, spaces.Box) or len(act_space.shape) != 1:
        raise DatasetError(f"{resolved}: only flat continuous (Box) action spaces are supported, got {act_space}")
    obs_dim = spaces.flatdim(obs_space) if isinstance(obs_space, (spaces.Dict, spaces.Tuple, spaces.Box)) else None
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ARRAY_ORDER}
    episode_ids: list[int] = []
    episodes = mds.iterate_episodes()  # Minari's public API: EpisodeData records in index order
    index = 0
    while True:
        episode_id = int(mds.episode_indices[index]) if index < len(mds.episode_indices) else -1
        where = f"{resolved}: episode {episode_id}"
        try:
            episode = next(episodes)
        except StopIteration:
            break
        except (KeyError, ValueError, AssertionError, OSError) as exc:
            keys = _hdf5_keys(data_path, episode_id)
            hint = f"; observation keys in the file: {keys}" if keys is not None else ""
            expected = list(obs_space.spaces) if isinstance(obs_space, spaces.Dict) else obs_space
            raise DatasetError(
                f"{where}: cannot be read ({exc!r}); the observation space expects {expected}{hint}"
            ) from exc
        index += 1
        for field in ("observations", "actions", "rewards", "terminations", "truncations"):
            if getattr(episode, field, None) is None:
                raise DatasetError(f"{where}: missing field '{field}'")
        rewards = np.asarray(episode.rewards, dtype=np.float32).reshape(-1)
        length = rewards.shape[0]
        if length == 0:
            raise DatasetError(f"{where}: the episode has no steps")
        obs = _flatten(obs_space, episode.observations, length + 1, f"{where}: observations")
        actions = _flatten(act_space, episode.actions, length, f"{where}: actions")
        terminated = np.asarray(episode.terminations).reshape(-1)
        truncated = np.asarray(episode.truncations).reshape(-1)
        for name, flags in (("terminations", terminated), ("truncations", truncated)):
            if flags.shape != (length,):
                raise DatasetError(f"{where}: '{name}' has shape {flags.shape}, expected ({length},) like 'rewards'")
            if np.any(flags[:-1]):
                first = int(np.argmax(flags[:-1]))
                raise DatasetError(f"{where}: '{name}' is set at step {first} before the last step {length - 1}")
        terminal = np.zeros(length, dtype=np.float32)
        terminal[-1] = 1.0
        parts["observations"].append(obs[:-1])
        parts["next_observations"].append(obs[1:])
        parts["actions"].append(actions)
        parts["rewards"].append(rewards)
        parts["terminals"].append(terminal)
        parts["masks"].append(1.0 - terminated.astype(np.float32))
        episode_ids.append(episode_id)
    if not episode_ids:
        raise DatasetError(f"{resolved}: the dataset holds no episodes")
    actions = np.concatenate(parts["actions"])
    low, high = act_space.low.astype(np.float32), act_space.high.astype(np.float32)
    if np.any(actions < low - 1e-6) or np.any(actions > high + 1e-6):
        raise DatasetError(
            f"{resolved}: actions lie outside the action space [{low.min():.4g}, {high.max():.4g}] "
            f"(data range [{actions.min():.4g}, {actions.max():.4g}])"
        )
    if action_clip_eps is not None:
        actions = np.clip(actions, low + action_clip_eps, high - action_clip_eps).astype(np.float32)
    dataset = OfflineDataset(
        observations=np.concatenate(parts["observations"]),
        actions=actions,
        rewards=np.concatenate(parts["rewards"]) + np.float32(reward_shift),
        next_observations=np.concatenate(parts["next_observations"]),
        terminals=np.concatenate(parts["terminals"]),
        masks=np.concatenate(parts["masks"]),
        name=f"minari:{resolved}",
        info={
            "source": "minari",
            "dataset_id": resolved,
            "path": data_path,
            "episode_ids": episode_ids,
            "reward_shift": float(reward_shift),
            "action_clip_eps": action_clip_eps,
            "observation_space": obs_space,
            "action_space": act_space,
            "env_spec": mds.env_spec,
            "env_checked": False,
        },
    )
    if obs_dim is not None and dataset.obs_dim != obs_dim:
        raise DatasetError(f"{resolved}: flattened obs dim {dataset.obs_dim} != flatdim of the space {obs_dim}")
    if check_env and mds.env_spec is not None:
        _check_recovered_env(mds, dataset, resolved)
        dataset.info["env_checked"] = True
    return dataset


def _check_recovered_env(mds: Any, dataset: OfflineDataset, resolved: str) -> None:
    from gymnasium import spaces

    try:
        env = mds.recover_environment()
    except Exception as exc:  # gymnasium raises many types (NameNotFound, ImportError, DependencyNotInstalled, ...)
        raise DatasetError(
            f"{resolved}: the recorded env {mds.env_spec.id!r} cannot be created ({exc!r}); install its package or "
            "pass check_env=False to skip the env check"
        ) from exc
    try:
        if _signature(env.observation_space) != _signature(mds.observation_space):
            raise DatasetError(
                f"{resolved}: the dataset's observation space {mds.observation_space} does not match the env "
                f"{mds.env_spec.id!r} observation space {env.observation_space}"
            )
        check_spaces(dataset, spaces.flatten_space(env.observation_space), env.action_space)
    finally:
        env.close()
