"""Hyperparameter checks, each defined once; every public constructor that takes the value calls the same check.

The value checks that need numpy only are in :mod:`sb3_cfp.common.checks` (so that the networks, the flow maths
and the toy import no Stable-Baselines3); this module holds the checks of the model's arguments that need gymnasium
or the chunk replay buffer. Errors name the parameter and the value, so a bad
YAML entry or keyword argument is found at once.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from sb3_cfp.common.buffers import ChunkReplayBuffer


def check_env_id(env_id: str) -> str:
    """A registered gymnasium id (``import sb3_cfp`` registers the project's ids first).

    :param env_id: the id
    :raises ValueError: naming the id, with similar registered ids
    """
    if env_id not in gym.registry:
        close = [k for k in gym.registry if env_id.split("-")[0] in k][:8]
        raise ValueError(f"unknown env id {env_id!r}" + (f"; similar registered ids: {close}" if close else ""))
    return env_id


def check_replay_buffer_class(cls: Any) -> Any:
    """``replay_buffer_class``: None (the chunk buffer) or a subclass of it.

    :param cls: the class
    :raises TypeError: for any other class
    """
    if cls is None:
        return ChunkReplayBuffer
    if not (isinstance(cls, type) and issubclass(cls, ChunkReplayBuffer)):
        raise TypeError(f"flow algorithms need a ChunkReplayBuffer (sub)class as replay_buffer_class, got {cls!r}")
    return cls


def check_no_memory_optimisation(value: Any) -> bool:
    """``optimize_memory_usage`` must be False.

    :param value: the value
    :raises ValueError: for True
    """
    if value:
        raise ValueError("optimize_memory_usage=True is not supported: chunks need next_observations stored apart")
    return False
