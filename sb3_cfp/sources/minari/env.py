"""The env that belongs to a local Minari dataset, flattened the way :func:`sb3_cfp.sources.minari.load.load_minari`
flattens the dataset's observations.

:func:`make_minari_env` recovers the env recorded in the dataset (``MinariDataset.recover_environment``, a plain
``gymnasium.make`` of the stored spec: no download), wraps ``Dict``/``Tuple`` observations in
``gymnasium.wrappers.FlattenObservation`` (the loader uses the same ``gymnasium.spaces.flatten`` order), casts them
to float32 and copies ``info["success"]`` to ``info["is_success"]`` so SB3's ``EvalCallback`` reports a success
rate.
"""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_cfp.sources.minari.facts import resolve_minari_dataset
from sb3_cfp.sources.wrappers import IsSuccessWrapper


def flatten_env(env: gym.Env, success_info: bool = True) -> gym.Env:
    """Flatten ``Dict``/``Tuple`` observations to float32 (as the loader) and optionally add ``info["is_success"]``.

    :param env: a gymnasium env
    :param success_info: wrap in :class:`~sb3_cfp.sources.wrappers.IsSuccessWrapper` (the env's step info must hold
        ``success``, as gymnasium-robotics' maze and Adroit envs do)
    """
    if isinstance(env.observation_space, (spaces.Dict, spaces.Tuple)):
        env = gym.wrappers.FlattenObservation(env)
    if not isinstance(env.observation_space, spaces.Box):
        raise ValueError(f"cannot flatten the observation space {env.observation_space} to a float vector")
    if env.observation_space.dtype != np.float32:
        box = env.observation_space
        float_space = spaces.Box(box.low.astype(np.float32), box.high.astype(np.float32), box.shape, np.float32)
        env = gym.wrappers.TransformObservation(env, lambda obs: np.asarray(obs, dtype=np.float32), float_space)
    if success_info:
        env = IsSuccessWrapper(env)
    return env


def make_minari_env(
    dataset_id: str,
    dataset_dir: str | os.PathLike[str] | None = None,
    eval_env: bool = False,
    success_info: bool = True,
    **make_kwargs: Any,
) -> gym.Env:
    """Create the flattened env recorded in a local Minari dataset.

    :param dataset_id: the Minari id (see :func:`sb3_cfp.sources.minari.facts.resolve_minari_dataset`)
    :param dataset_dir: local Minari root (default ``$MINARI_DATASETS_PATH`` or ``~/.minari/datasets``)
    :param eval_env: use the dataset's evaluation env spec when it has one
    :param success_info: copy ``info["success"]`` to ``info["is_success"]`` (see :func:`flatten_env`)
    :param make_kwargs: forwarded to ``gymnasium.make`` (e.g. ``max_episode_steps``)
    :raises ValueError: when the dataset records no env
    """
    import minari

    resolved, data_path = resolve_minari_dataset(dataset_id, dataset_dir)
    mds = minari.MinariDataset(data_path)
    if mds.env_spec is None:
        raise ValueError(f"Minari dataset {resolved!r} records no env spec; create the env yourself")
    return flatten_env(mds.recover_environment(eval_env=eval_env, **make_kwargs), success_info=success_info)
