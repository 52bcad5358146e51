"""OGBench singletask environments under the dataset-style ids, e.g. ``cube-double-play-singletask-task2-v0``.

:func:`make_ogbench_env` builds ogbench's ``<domain>-singletask-task<N>-v0`` env (TimeLimit of the ogbench
registration: cube-double 500, cube-triple / cube-quadruple 1000, scene 750, puzzle-4x4 500) and adds:

- **success timing** ``"post"`` by default: reward, ``terminated`` and ``info["success"]`` describe s_{t+1}, the
  behaviour of ogbench 1.1.x that QC and FQL (the references the paper builds on) ran with. ogbench >= 1.2 defaults
  to ``"pre"`` (they describe s_t, like the offline labels). See seohongpark/ogbench#34 and ``docs/ogbench.md``.
- the **sparse** transform (0 on full success, else -1), on by default for scene (the CFP paper) and for the
  ``<domain>-play-sparse-singletask-task<N>-v0`` ids;
- ``info["is_success"]`` (a copy of ``info["success"]``) for SB3's ``EvalCallback``;
- an action space built once with float32 bounds (:func:`with_float32_actions`): ogbench's property builds a new
  ``Box`` from float64 bounds on every access, and gymnasium warns about the cast each time.

:func:`register_envs` registers every id with gymnasium through string entry points: registering imports neither
ogbench nor mujoco.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import gymnasium
import numpy as np

from sb3_cfp.sources.ogbench.facts import (
    DEFAULT_SUCCESS_TIMING,
    SUCCESS_TIMINGS,
    ogbench_env_ids,
    parse_ogbench_id,
    resolve_sparse,
)
from sb3_cfp.sources.wrappers import IsSuccessWrapper, SparseRewardWrapper

ENTRY_POINT = "sb3_cfp.sources.ogbench.env:make_ogbench_env"

ACTION_SPACE = gymnasium.spaces.Box(low=-1.0, high=1.0, shape=(5,), dtype=np.float32)
"""The action space of every ogbench manipspace env (``ManipSpaceEnv.action_space``: [-1, 1]^5, float32)."""


def _action_space(self: Any) -> gymnasium.spaces.Box:
    # A new space at each access, as ogbench's property makes: its unseeded sampler stays apart from SB3's.
    return gymnasium.spaces.Box(low=ACTION_SPACE.low, high=ACTION_SPACE.high, dtype=np.float32)


@functools.cache
def with_float32_actions(env_class: type[gymnasium.Env]) -> type[gymnasium.Env]:
    """``env_class`` whose action space is :data:`ACTION_SPACE` built from float32 bounds, the same space without
    gymnasium's warning about casting ogbench's float64 bounds, and whose metadata declare its ``rgb_array`` render.

    :param env_class: an ogbench manipspace env class (``CubeEnv``, ``PuzzleEnv``, ``SceneEnv``)
    """
    # ogbench's render() returns an RGB array; its class declares no render mode, so gymnasium (and SB3, which
    # makes envs from ids with render_mode="rgb_array") would warn.
    metadata = {**env_class.metadata, "render_modes": ["rgb_array"]}
    return type(env_class.__name__, (env_class,), {"action_space": property(_action_space), "metadata": metadata})


def make_ogbench_base_env(ogbench_env_id: str, **kwargs: Any) -> gymnasium.Env:
    """``gymnasium.make`` of one of ogbench's own ids (e.g. ``cube-double-singletask-task2-v0``, ``cube-double-v0``),
    with the action space of :func:`with_float32_actions`.

    :param ogbench_env_id: an id that ogbench registers
    :param kwargs: forwarded to ``gymnasium.make`` (ogbench's env arguments, ``max_episode_steps``, ...)
    """
    import ogbench.manipspace  # noqa: F401  (registers the ogbench envs)

    spec = gymnasium.spec(ogbench_env_id)
    env_class = spec.entry_point
    if isinstance(env_class, str):
        env_class = gymnasium.envs.registration.load_env_creator(env_class)
    return gymnasium.make(dataclasses.replace(spec, entry_point=with_float32_actions(env_class)), **kwargs)


def make_ogbench_env(
    env_id: str,
    success_timing: str = DEFAULT_SUCCESS_TIMING,
    sparse: bool | None = None,
    max_episode_steps: int | None = None,
    **kwargs: Any,
) -> gymnasium.Env:
    """Make an OGBench singletask env from a dataset-style id.

    :param env_id: e.g. ``cube-double-play-singletask-task2-v0`` (``-singletask-v0``: default task;
        ``-play-sparse-``: sparse rewards)
    :param success_timing: ``"post"`` (default; r, terminated and success of s_{t+1}, ogbench 1.1.x) or ``"pre"``
        (of s_t, the ogbench >= 1.2 default)
    :param sparse: sparse rewards (0 on full success, else -1); ``None``: on for ``-sparse`` ids and scene
    :param max_episode_steps: ``None``: the ogbench time limit; ``-1``: no TimeLimit (used by the gymnasium
        registration, whose own TimeLimit then applies); otherwise that limit
    :param kwargs: forwarded to ogbench's env (e.g. ``terminate_at_goal=False``)
    :raises ValueError: for an unknown id, a bad ``success_timing`` or a contradictory ``sparse``
    """
    parsed = parse_ogbench_id(env_id)
    if success_timing not in SUCCESS_TIMINGS:
        raise ValueError(f"success_timing must be one of {SUCCESS_TIMINGS}, got {success_timing!r}")
    use_sparse = resolve_sparse(parsed, sparse)
    try:
        import ogbench.manipspace  # noqa: F401  (registers the ogbench envs)
    except ImportError as exc:
        raise ImportError("OGBench envs need the ogbench package: pip install 'sb3-cfp[ogbench]'") from exc
    make_kwargs: dict[str, Any] = {"success_timing": success_timing, **kwargs}
    if max_episode_steps is not None:
        make_kwargs["max_episode_steps"] = max_episode_steps
    env = make_ogbench_base_env(parsed.ogbench_env_id, **make_kwargs)
    if use_sparse:
        env = SparseRewardWrapper(env)
    return IsSuccessWrapper(env)


def register_envs() -> None:
    """Register all ids of :func:`ogbench_env_ids` with gymnasium (idempotent; imports no simulator).

    Each id gets the domain's time limit as ``max_episode_steps``, so ``gymnasium.make(id, max_episode_steps=n)``
    works as usual; the inner ogbench env is then built without its own TimeLimit.
    """
    for env_id in ogbench_env_ids():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point=ENTRY_POINT,
            max_episode_steps=parse_ogbench_id(env_id).spec.time_limit,
            kwargs={"env_id": env_id, "max_episode_steps": -1},
        )
