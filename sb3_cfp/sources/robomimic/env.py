"""Robomimic low-dim tasks (Lift, Can, Square) as gymnasium envs, built on robosuite without the ``robomimic`` package.

The ``robomimic`` package does not work with robosuite 1.5 from PyPI (it imports ``mujoco_py``), and the reference
code (QC, ``envs/robomimic_utils.py``) uses it only to read a dataset's ``env_args``, build the robosuite env and pick
four observation keys. This module does the same directly:

- **Construction.** From a task name (``lift`` / ``can`` / ``square``) with robomimic's standard settings
  (:func:`standard_env_meta`), or from the ``env_args`` attribute of a robomimic hdf5 file (:func:`read_env_meta`).
  Legacy part-controller configs (robosuite <= 1.4, ``{"type": "OSC_POSE", ...}``) are converted with robosuite's
  ``refactor_composite_controller_config``. Renderers, cameras and reward shaping are always switched off, object
  observations on, and robosuite's own horizon is ignored (``ignore_done=True``): the time limit is the wrapper's.
- **Observation.** The concatenation of ``robot0_eef_pos`` (3), ``robot0_eef_quat`` (4), ``robot0_gripper_qpos`` (2)
  and ``object`` (robosuite's ``object-state``; 10 for Lift, 14 for Can and Square), as float32: Lift 19-d, Can and
  Square 23-d. This is exactly the order of :func:`sb3_cfp.sources.robomimic.load.load_robomimic`.
- **Action.** ``Box(-1, 1, (7,))``: OSC_POSE deltas (xyz, axis-angle) and the gripper (-1 open, +1 closed).
- **Reward and termination (as QC).** ``reward = success - 1`` (0 on a success state, else -1: the sparse robosuite
  reward shifted by ``reward_shift=-1``), and the episode terminates on success. ``info["success"]`` and
  ``info["is_success"]`` (read by SB3's ``EvalCallback``) hold the success flag.
- **Time limits.** The registered ids use the reference code's limits, lift 300, can 300, square 400 steps
  (:data:`MAX_EPISODE_STEPS`, enforced by gymnasium's ``TimeLimit``). The CFP paper's table of environments lists an
  episode length of 500 for all three (robomimic's MH horizon); pass ``max_episode_steps=500`` to ``gymnasium.make``
  to use that instead.

Registered ids: ``{lift,can,square}-{mh,ph}-low_dim`` (the dataset type only names the matching dataset; the env is
the same). ``gymnasium.make("lift-mh-low_dim", dataset_path=...)`` builds the env from that file's ``env_args``.
"""

from __future__ import annotations

import copy
import importlib.metadata
import json
import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_cfp.sources.data_dir import relative_path_note
from sb3_cfp.sources.robomimic.facts import (
    DATASET_TYPES,
    DEFAULT_OBS_KEYS,
    ENV_NAME_TO_TASK,
    MAX_EPISODE_STEPS,
    PAPER_EPISODE_LENGTH,
    TASK_TO_ENV_NAME,
    check_task,
    env_id,
)

ROBOSUITE_ENV_TYPE: int = 1
"""The ``type`` field robomimic writes into ``env_args`` for robosuite envs."""

# robomimic observation key -> robosuite observation key (all other keys are identical)
_ROBOMIMIC_TO_ROBOSUITE_KEY: dict[str, str] = {"object": "object-state"}

# settings forced on every env: low-dim only, no rendering, sparse reward, time limit handled by the wrapper
_FORCED_ENV_KWARGS: dict[str, Any] = {
    "has_renderer": False,
    "has_offscreen_renderer": False,
    "use_camera_obs": False,
    "use_object_obs": True,
    "ignore_done": True,
    "reward_shaping": False,
}


def robosuite_obs_key(key: str) -> str:
    """The robosuite name of a robomimic observation key (``object`` -> ``object-state``).

    :param key: robomimic observation key
    """
    return _ROBOMIMIC_TO_ROBOSUITE_KEY.get(key, key)


def robomimic_obs_key(key: str) -> str:
    """The robomimic name of a robosuite observation key (``object-state`` -> ``object``).

    :param key: robosuite observation key
    """
    for rm_key, rs_key in _ROBOMIMIC_TO_ROBOSUITE_KEY.items():
        if key == rs_key:
            return rm_key
    return key


def standard_env_meta(task: str) -> dict[str, Any]:
    """Robomimic's standard robosuite settings for a task, in the ``env_args`` format of robomimic hdf5 files.

    Panda robot, composite ``BASIC`` controller (OSC_POSE arm, delta actions), 20 Hz control, object observations,
    no cameras, sparse reward.

    :param task: ``lift``, ``can`` or ``square``
    :return: ``{"env_name", "env_version", "type", "env_kwargs"}``
    """
    check_task(task)
    from robosuite.controllers import load_composite_controller_config

    controller = load_composite_controller_config(controller="BASIC", robot="Panda")
    # the BASIC config also lists torso/head/base/legs/left parts, which robosuite drops (with a warning) for Panda
    controller["body_parts"] = {"right": controller["body_parts"]["right"]}
    env_kwargs: dict[str, Any] = {
        "robots": ["Panda"],
        "controller_configs": controller,
        "control_freq": 20,
        "horizon": PAPER_EPISODE_LENGTH,
        "camera_names": [],
        "camera_heights": 84,
        "camera_widths": 84,
        "camera_depths": False,
        **_FORCED_ENV_KWARGS,
    }
    return {
        "env_name": TASK_TO_ENV_NAME[task],
        "env_version": importlib.metadata.version("robosuite"),
        "type": ROBOSUITE_ENV_TYPE,
        "env_kwargs": env_kwargs,
    }


def parse_env_meta(env_args: str | bytes | dict[str, Any], source: str = "env_args") -> dict[str, Any]:
    """Parse and check an ``env_args`` record (JSON string or dict).

    :param env_args: the ``data.attrs["env_args"]`` value of a robomimic hdf5 file
    :param source: where it came from, for error messages
    :raises ValueError: when it is not a robosuite env record
    """
    if isinstance(env_args, bytes):
        env_args = env_args.decode("utf-8")
    if isinstance(env_args, str):
        try:
            meta = json.loads(env_args)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{source}: 'env_args' is not valid JSON ({exc})") from exc
    else:
        meta = copy.deepcopy(dict(env_args))
    missing = [k for k in ("env_name", "env_kwargs") if k not in meta]
    if missing:
        raise ValueError(f"{source}: 'env_args' lacks {missing} (got keys {sorted(meta)})")
    env_type = meta.get("type", ROBOSUITE_ENV_TYPE)
    if env_type != ROBOSUITE_ENV_TYPE:
        raise ValueError(
            f"{source}: 'env_args' has type {env_type!r}; only robosuite envs (type {ROBOSUITE_ENV_TYPE}) are supported"
        )
    if not isinstance(meta["env_kwargs"], dict):
        raise ValueError(f"{source}: 'env_args[\"env_kwargs\"]' must be a dict, got {type(meta['env_kwargs'])}")
    return meta


def read_env_meta(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read the ``env_args`` attribute of the ``data`` group of a robomimic hdf5 file.

    :param path: the hdf5 file
    :raises FileNotFoundError: when the file does not exist
    :raises ValueError: when the file has no ``data`` group or no ``env_args`` attribute
    """
    import h5py

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"robomimic dataset file {path!r} does not exist{relative_path_note(path)}")
    with h5py.File(path, "r") as f:
        if "data" not in f:
            raise ValueError(f"{path}: no 'data' group (top-level keys: {sorted(f.keys())}); not a robomimic file")
        if "env_args" not in f["data"].attrs:
            raise ValueError(
                f"{path}: the 'data' group has no 'env_args' attribute (attributes: {sorted(f['data'].attrs)}); "
                "pass task=... to build the env with the standard settings instead"
            )
        env_args = f["data"].attrs["env_args"]
    return parse_env_meta(env_args, source=path)


def make_robosuite_env(env_meta: dict[str, Any], **overrides: Any) -> Any:
    """Create the robosuite env described by ``env_meta`` (low-dim, no rendering, no robosuite horizon).

    :param env_meta: an ``env_args`` record (:func:`standard_env_meta` or :func:`read_env_meta`)
    :param overrides: extra keyword arguments for ``robosuite.make`` (applied last)
    :return: the robosuite env
    """
    import robosuite
    from robosuite.controllers.composite.composite_controller_factory import refactor_composite_controller_config

    meta = parse_env_meta(env_meta)
    kwargs = copy.deepcopy(meta["env_kwargs"])
    robots = kwargs.get("robots", "Panda")
    robot_list = [robots] if isinstance(robots, str) else list(robots)
    if len(robot_list) != 1:
        raise ValueError(f"only single-robot robomimic tasks are supported, env_args has robots={robots!r}")
    if kwargs.get("controller_configs") is not None:
        # robosuite <= 1.4 datasets store a part-controller config ({"type": "OSC_POSE", ...})
        kwargs["controller_configs"] = refactor_composite_controller_config(
            kwargs["controller_configs"], robot_list[0], ["right"]
        )
    kwargs.update(_FORCED_ENV_KWARGS)
    kwargs.update(overrides)
    return robosuite.make(meta["env_name"], **kwargs)


def _flatten_obs(obs: dict[str, np.ndarray], obs_keys: Sequence[str]) -> np.ndarray:
    parts = []
    for key in obs_keys:
        rs_key = robosuite_obs_key(key)
        if rs_key not in obs:
            available = sorted(robomimic_obs_key(k) for k in obs)
            raise ValueError(f"observation key {key!r} is not provided by the robosuite env; available: {available}")
        parts.append(np.asarray(obs[rs_key], dtype=np.float32).reshape(-1))
    return np.concatenate(parts)


class RobomimicLowDimEnv(gym.Env):
    """A robomimic low-dim task (robosuite) with the gymnasium API and the reference code's reward/termination.

    Give ``task``, ``dataset_path`` or both (they must then agree). Without ``dataset_path`` the env uses
    robomimic's standard settings (:func:`standard_env_meta`); with it, the file's ``env_args``.

    :param task: ``lift``, ``can`` or ``square``
    :param dataset_path: a robomimic hdf5 file whose ``data.attrs["env_args"]`` describes the env
    :param obs_keys: robomimic observation keys, concatenated in this order
    :param max_episode_steps: truncate after this many steps; ``None`` (default) leaves the time limit to gymnasium's
        ``TimeLimit`` (the registered ids set the reference limits of :data:`MAX_EPISODE_STEPS`)
    :param reward_shift: added to the sparse success reward (-1 as the reference code: 0 on success, else -1)
    :param terminate_on_success: end the episode (``terminated=True``) on the first success state
    :param env_kwargs: extra ``robosuite.make`` keyword arguments (override the settings above)
    :param render_mode: ``None`` or ``"rgb_array"``: :meth:`render` then draws ``render_camera`` with a
        ``mujoco.Renderer`` created on the first call (needs a working ``MUJOCO_GL`` backend, e.g. ``egl``; nothing
        is created when the env is never rendered)
    :param render_camera: camera used by :meth:`render` (robomimic's default view is ``agentview``)
    :param render_size: ``(height, width)`` of rendered frames
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        task: str | None = None,
        dataset_path: str | os.PathLike[str] | None = None,
        obs_keys: Sequence[str] = DEFAULT_OBS_KEYS,
        max_episode_steps: int | None = None,
        reward_shift: float = -1.0,
        terminate_on_success: bool = True,
        env_kwargs: dict[str, Any] | None = None,
        render_mode: str | None = None,
        render_camera: str = "agentview",
        render_size: tuple[int, int] = (256, 256),
    ) -> None:
        super().__init__()
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"unsupported render_mode {render_mode!r}; RobomimicLowDimEnv offers None or 'rgb_array'")
        if task is None and dataset_path is None:
            raise ValueError("RobomimicLowDimEnv needs a task ('lift', 'can', 'square') or a dataset_path")
        if dataset_path is not None:
            env_meta = read_env_meta(dataset_path)
            file_task = ENV_NAME_TO_TASK.get(env_meta["env_name"])
            if task is not None and file_task != check_task(task):
                raise ValueError(
                    f"task {task!r} does not match the env of {os.fspath(dataset_path)!r} "
                    f"(env_name {env_meta['env_name']!r})"
                )
            task = file_task
        else:
            assert task is not None
            env_meta = standard_env_meta(check_task(task))
        if max_episode_steps is not None and max_episode_steps <= 0:
            raise ValueError(f"max_episode_steps must be positive or None, got {max_episode_steps}")
        if not obs_keys:
            raise ValueError("obs_keys must name at least one observation key")
        self.task: str | None = task
        self.env_meta: dict[str, Any] = env_meta
        self.obs_keys: tuple[str, ...] = tuple(obs_keys)
        self.max_episode_steps = max_episode_steps
        self.reward_shift = float(reward_shift)
        self.terminate_on_success = bool(terminate_on_success)
        self.render_mode = render_mode
        self.render_camera = render_camera
        self.render_size = (int(render_size[0]), int(render_size[1]))
        self._renderer: Any = None
        self._renderer_model: Any = None
        self.robosuite_env = make_robosuite_env(env_meta, **(env_kwargs or {}))
        obs_dim = _flatten_obs(self.robosuite_env.observation_spec(), self.obs_keys).shape[0]
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float32)
        low, high = self.robosuite_env.action_spec
        if not (np.all(low == -1.0) and np.all(high == 1.0)):
            raise ValueError(f"expected a [-1, 1] robosuite action spec, got [{low}, {high}]")
        self.action_space = spaces.Box(-1.0, 1.0, shape=low.shape, dtype=np.float32)
        self._elapsed_steps = 0

    def _seed_robosuite(self, seed: int) -> None:
        # robosuite's placement samplers and robot init noise share ``env.rng``; reseed that generator in place
        self.robosuite_env.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the robosuite env (new object placement).

        :param seed: reseeds robosuite's random generator (object placement, initial joint noise)
        :param options: unused
        """
        super().reset(seed=seed)
        if seed is not None:
            self._seed_robosuite(seed)
        obs = self.robosuite_env.reset()
        self._elapsed_steps = 0
        return _flatten_obs(obs, self.obs_keys), {"success": False, "is_success": False}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply one 20 Hz control step.

        :param action: 7-d action in [-1, 1]
        :return: obs, reward (success + reward_shift), terminated (success), truncated (time limit), info
        """
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape != self.action_space.shape:
            raise ValueError(f"expected an action of shape {self.action_space.shape}, got {action.shape}")
        obs, _, _, _ = self.robosuite_env.step(np.clip(action, -1.0, 1.0))
        self._elapsed_steps += 1
        success = bool(self.robosuite_env._check_success())
        reward = float(success) + self.reward_shift
        terminated = success and self.terminate_on_success
        truncated = self.max_episode_steps is not None and self._elapsed_steps >= self.max_episode_steps
        info = {"success": success, "is_success": success}
        return _flatten_obs(obs, self.obs_keys), reward, terminated, bool(truncated and not terminated), info

    def render(self) -> np.ndarray | None:
        """An RGB frame ``(height, width, 3)`` uint8 of ``render_camera`` (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array":
            gym.logger.warn("RobomimicLowDimEnv.render() called without render_mode='rgb_array'; returning None")
            return None
        import mujoco

        sim = self.robosuite_env.sim
        model = sim.model._model
        if self._renderer is None or self._renderer_model is not model:  # robosuite rebuilds the model on reset
            if self._renderer is not None:
                self._renderer.close()
            height, width = self.render_size
            self._renderer = mujoco.Renderer(model, height=height, width=width)
            self._renderer_model = model
        self._renderer.update_scene(sim.data._data, camera=self.render_camera)
        return self._renderer.render()

    def close(self) -> None:
        """Close the robosuite env and the renderer, if one was created."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
            self._renderer_model = None
        self.robosuite_env.close()


def register_envs() -> None:
    """Register ``{lift,can,square}-{mh,ph}-low_dim`` with gymnasium (string entry points; safe to call twice)."""
    for task, limit in MAX_EPISODE_STEPS.items():
        for dataset_type in DATASET_TYPES:
            name = env_id(task, dataset_type)
            if name in gym.registry:
                continue
            gym.register(
                id=name,
                entry_point="sb3_cfp.sources.robomimic.env:RobomimicLowDimEnv",
                max_episode_steps=limit,
                kwargs={"task": task},
            )
