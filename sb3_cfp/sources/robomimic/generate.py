"""Scripted demonstrations for the robomimic Lift and Can tasks, written in exactly the robomimic MH hdf5 layout.

The official robomimic MH files need a download. These scripted demos are a stand-in for tests and examples that
must run on *real robosuite data* offline. **They are synthetic scripted data, not MH**: every file is marked with
``data.attrs["sb3_cfp_source"] = "scripted"``, the loader reports ``info["source"] == "scripted"``, and
:func:`sb3_cfp.sources.robomimic.load.load_robomimic` refuses to serve such a file under an ``-mh-``/``-ph-`` name.

Controller: a phase-based proportional controller on ``robot0_eef_pos`` and the object position, sent through the
default OSC_POSE controller (no rotation command). Gaussian noise of standard deviation ``sigma`` is added to the
normalised xyz command (before clipping to [-1, 1]). Mixing noise levels (default 0.05 / 0.2 / 0.5, labelled
``better`` / ``okay`` / ``worse`` as MH's operator-quality filter keys) mimics MH's mixed quality. Each episode stops
``post_success_steps`` steps after the first success state (or at the task's time limit).

- **Lift:** above the cube -> down to the cube -> close -> lift.
- **Can:** above the can -> down -> close -> lift -> carry over the target bin compartment -> lower -> open -> up
  (PickPlaceCan counts a success only once the gripper has left the can).
- **Square** is not scripted: NutAssemblySquare needs the gripper aligned with the nut handle's yaw and the nut's
  square hole aligned with the peg (a rotation-controlled grasp and insertion), which this position-only controller
  does not do.

Layout written (robomimic ``dataset_states_to_obs.py`` with ``--done_mode 2``):

- ``data`` attrs: ``total`` (number of samples), ``env_args`` (JSON: ``env_name``, ``env_version``, ``type``,
  ``env_kwargs``), ``sb3_cfp_source="scripted"``, ``sb3_cfp_generator`` (JSON of the generator settings);
- ``data/demo_N`` attrs: ``num_samples``, ``model_file`` (MJCF XML), ``ep_meta`` (JSON), ``noise_std``,
  ``success``; datasets ``actions`` (T, 7), ``rewards`` (T,) = r(s') (1 on success states), ``dones`` (T,) = 1 when
  s' is a success state or t is the last step, ``states`` (T, D) MuJoCo states of s_t, ``obs/<key>`` and
  ``next_obs/<key>`` under robomimic's key names (``object`` = robosuite ``object-state``);
- ``mask/train``, ``mask/valid`` (about 10 % of the demos), ``mask/better``, ``mask/okay``, ``mask/worse``: arrays of
  demo names (bytes).

Command line (prints the success rate)::

    python -m sb3_cfp.sources.robomimic --task lift --episodes 50 --out data/lift_scripted.hdf5
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_cfp.sources.robomimic.env import make_robosuite_env, robomimic_obs_key, standard_env_meta
from sb3_cfp.sources.robomimic.facts import MAX_EPISODE_STEPS, SCRIPTED_SOURCE, SOURCE_ATTR

SCRIPTED_TASKS: tuple[str, ...] = ("lift", "can")
"""Tasks with a scripted controller."""


DEFAULT_NOISE_LEVELS: dict[str, float] = {"better": 0.05, "okay": 0.2, "worse": 0.5}
"""Noise standard deviation per quality label, cycled over the episodes."""

# position error (m) that maps to a full-scale OSC command: 1.0 action unit = 0.05 m, so a gain of 10 reaches the
# action bound at 0.1 m of error and behaves proportionally (about half the error per step) closer in
_POSITION_GAIN: float = 10.0
_GRIPPER_OPEN: float = -1.0
_GRIPPER_CLOSED: float = 1.0


def _move(eef: np.ndarray, target: np.ndarray, gripper: float) -> np.ndarray:
    action = np.zeros(7)
    action[:3] = np.clip(_POSITION_GAIN * (target - eef), -1.0, 1.0)
    action[6] = gripper
    return action


class ScriptedPolicy:
    """Base class of the phase-based scripted controllers.

    :param env: the robosuite env the policy acts in (read for task geometry, never stepped)
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        self.phase = 0
        self.phase_steps = 0

    def _next_phase(self) -> None:
        self.phase += 1
        self.phase_steps = 0

    def reset(self) -> None:
        """Start a new episode (call after ``env.reset()``)."""
        self.phase = 0
        self.phase_steps = 0

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The noiseless 7-d action for a robosuite observation dict.

        :param obs: robosuite observation dict
        """
        raise NotImplementedError


class LiftPolicy(ScriptedPolicy):
    """Lift: above the cube, down, close, lift."""

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        eef, cube = obs["robot0_eef_pos"], obs["cube_pos"]
        self.phase_steps += 1
        if self.phase == 0:  # above the cube, gripper open
            target = cube + np.array([0.0, 0.0, 0.06])
            if np.linalg.norm((target - eef)[:2]) < 0.01 and abs(target[2] - eef[2]) < 0.02 or self.phase_steps > 60:
                self._next_phase()
            return _move(eef, target, _GRIPPER_OPEN)
        if self.phase == 1:  # down to the cube
            target = cube + np.array([0.0, 0.0, -0.005])
            if np.linalg.norm(target - eef) < 0.01 or self.phase_steps > 40:
                self._next_phase()
            return _move(eef, target, _GRIPPER_OPEN)
        if self.phase == 2:  # close
            if self.phase_steps >= 8:
                self._next_phase()
            return _move(eef, cube, _GRIPPER_CLOSED)
        # lift
        target = np.array([eef[0], eef[1], self.env.model.mujoco_arena.table_offset[2] + 0.2])
        return _move(eef, target, _GRIPPER_CLOSED)


class CanPolicy(ScriptedPolicy):
    """PickPlaceCan: above the can, down, close, lift, carry over the target compartment, lower, open, up."""

    _CARRY_HEIGHT: float = 0.2  # above the bins' reference height

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        eef, can = obs["robot0_eef_pos"], obs["Can_pos"]
        goal = self.env.target_bin_placements[self.env.object_id]
        carry_z = self.env.bin2_pos[2] + self._CARRY_HEIGHT
        self.phase_steps += 1
        if self.phase == 0:  # above the can
            target = can + np.array([0.0, 0.0, 0.08])
            if np.linalg.norm((target - eef)[:2]) < 0.01 and abs(target[2] - eef[2]) < 0.02 or self.phase_steps > 80:
                self._next_phase()
            return _move(eef, target, _GRIPPER_OPEN)
        if self.phase == 1:  # down
            target = can.copy()
            if np.linalg.norm(target - eef) < 0.01 or self.phase_steps > 40:
                self._next_phase()
            return _move(eef, target, _GRIPPER_OPEN)
        if self.phase == 2:  # close
            if self.phase_steps >= 10:
                self._next_phase()
            return _move(eef, can, _GRIPPER_CLOSED)
        if self.phase == 3:  # lift
            target = np.array([eef[0], eef[1], carry_z])
            if abs(carry_z - eef[2]) < 0.03 or self.phase_steps > 60:
                self._next_phase()
            return _move(eef, target, _GRIPPER_CLOSED)
        if self.phase == 4:  # carry over the target compartment
            target = np.array([goal[0], goal[1], carry_z])
            if np.linalg.norm((target - eef)[:2]) < 0.02 or self.phase_steps > 100:
                self._next_phase()
            return _move(eef, target, _GRIPPER_CLOSED)
        if self.phase == 5:  # lower into the bin
            target = np.array([goal[0], goal[1], goal[2] + 0.1])
            if abs(target[2] - eef[2]) < 0.02 or self.phase_steps > 40:
                self._next_phase()
            return _move(eef, target, _GRIPPER_CLOSED)
        if self.phase == 6:  # open
            if self.phase_steps >= 10:
                self._next_phase()
            return _move(eef, eef, _GRIPPER_OPEN)
        # move up, away from the can
        return _move(eef, np.array([eef[0], eef[1], carry_z]), _GRIPPER_OPEN)


_POLICIES: dict[str, type[ScriptedPolicy]] = {"lift": LiftPolicy, "can": CanPolicy}


@dataclasses.dataclass
class Episode:
    """One recorded episode (robomimic names; ``obs``/``next_obs`` map key -> (T, ...) arrays)."""

    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    states: np.ndarray
    obs: dict[str, np.ndarray]
    next_obs: dict[str, np.ndarray]
    model_file: str
    ep_meta: dict[str, Any]
    noise_std: float
    success: bool

    def __len__(self) -> int:
        return int(self.actions.shape[0])


def _low_dim_obs(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    # every low-dim robosuite key under its robomimic name; the aggregate proprio-state key is left out (as robomimic)
    return {
        robomimic_obs_key(k): np.array(v, dtype=np.float64, copy=True)
        for k, v in obs.items()
        if not k.endswith("proprio-state") and not k.endswith("_image") and not k.endswith("_depth")
    }


def _seed_env(env: Any, seed: int) -> None:
    env.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state


def record_episode(
    env: Any,
    policy: ScriptedPolicy,
    noise_std: float,
    rng: np.random.Generator,
    max_steps: int,
    post_success_steps: int = 10,
) -> Episode:
    """Run one scripted episode and record it in robomimic form.

    :param env: a robosuite env (already seeded)
    :param policy: the scripted policy for this env
    :param noise_std: standard deviation of the Gaussian noise added to the xyz command
    :param rng: noise generator
    :param max_steps: time limit
    :param post_success_steps: steps recorded after the first success state
    """
    obs = env.reset()
    policy.reset()
    model_file = env.sim.model.get_xml()
    ep_meta = env.get_ep_meta() if hasattr(env, "get_ep_meta") else {}
    actions, rewards, states, obs_list, next_obs_list = [], [], [], [], []
    first_success: int | None = None
    for t in range(max_steps):
        action = policy.act(obs)
        action[:3] += rng.normal(0.0, noise_std, size=3)
        action = np.clip(action, -1.0, 1.0)
        states.append(np.array(env.sim.get_state().flatten()))
        obs_list.append(_low_dim_obs(obs))
        obs, _, _, _ = env.step(action)
        success = bool(env._check_success())
        actions.append(action)
        rewards.append(float(success))
        next_obs_list.append(_low_dim_obs(obs))
        if success and first_success is None:
            first_success = t
        if first_success is not None and t - first_success >= post_success_steps:
            break
    rewards_arr = np.asarray(rewards, dtype=np.float64)
    dones = rewards_arr.copy()
    dones[-1] = 1.0  # done_mode 2: success state or last step
    keys = list(obs_list[0])
    return Episode(
        actions=np.asarray(actions, dtype=np.float64),
        rewards=rewards_arr,
        dones=dones,
        states=np.asarray(states, dtype=np.float64),
        obs={k: np.stack([o[k] for o in obs_list]) for k in keys},
        next_obs={k: np.stack([o[k] for o in next_obs_list]) for k in keys},
        model_file=model_file,
        ep_meta=dict(ep_meta),
        noise_std=float(noise_std),
        success=first_success is not None,
    )


def write_robomimic_hdf5(
    path: str | os.PathLike[str],
    episodes: Sequence[Episode],
    env_meta: dict[str, Any],
    quality: Sequence[str] | None = None,
    valid_fraction: float = 0.1,
    source: str = SCRIPTED_SOURCE,
    generator_info: dict[str, Any] | None = None,
) -> None:
    """Write episodes in the robomimic MH hdf5 layout (see the module docstring).

    :param path: output file (overwritten)
    :param episodes: the episodes, stored as ``demo_0``, ``demo_1``, ...
    :param env_meta: the ``env_args`` record
    :param quality: one quality label per episode (``mask/<label>`` filter keys); ``None`` writes none
    :param valid_fraction: fraction of demos (the last ones, at least one when there are two or more demos) put into
        ``mask/valid``; the rest form ``mask/train``
    :param source: the ``sb3_cfp_source`` attribute
    :param generator_info: JSON-serialisable generator settings stored in ``sb3_cfp_generator``
    """
    import h5py

    if not episodes:
        raise ValueError("no episodes to write")
    if quality is not None and len(quality) != len(episodes):
        raise ValueError(f"got {len(quality)} quality labels for {len(episodes)} episodes")
    names = [f"demo_{i}" for i in range(len(episodes))]
    n_valid = int(round(valid_fraction * len(names)))
    if len(names) >= 2:
        n_valid = min(max(n_valid, 1), len(names) - 1)
    else:
        n_valid = 0
    directory = os.path.dirname(os.fspath(path))
    if directory:
        os.makedirs(directory, exist_ok=True)
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        for name, ep in zip(names, episodes):
            g = data.create_group(name)
            g.attrs["num_samples"] = len(ep)
            g.attrs["model_file"] = ep.model_file
            g.attrs["ep_meta"] = json.dumps(ep.ep_meta)
            g.attrs["noise_std"] = ep.noise_std
            g.attrs["success"] = ep.success
            for field in ("actions", "rewards", "dones", "states"):
                g.create_dataset(field, data=getattr(ep, field))
            for group_name, values in (("obs", ep.obs), ("next_obs", ep.next_obs)):
                sub = g.create_group(group_name)
                for key, value in values.items():
                    sub.create_dataset(key, data=value)
        data.attrs["total"] = int(sum(len(ep) for ep in episodes))
        data.attrs["env_args"] = json.dumps(env_meta)
        data.attrs[SOURCE_ATTR] = source
        data.attrs["sb3_cfp_generator"] = json.dumps(generator_info or {})
        mask = f.create_group("mask")
        split = len(names) - n_valid
        mask.create_dataset("train", data=np.array(names[:split], dtype="S"))
        mask.create_dataset("valid", data=np.array(names[split:], dtype="S"))
        if quality is not None:
            for label in sorted(set(quality)):
                mask.create_dataset(label, data=np.array([n for n, q in zip(names, quality) if q == label], dtype="S"))


@dataclasses.dataclass
class GenerationResult:
    """Summary of :func:`generate_scripted_demos`.

    :param path: the written file
    :param attempted: number of episodes run
    :param successes: number of successful episodes
    :param written: number of demos written
    :param success_by_quality: (successes, attempts) per quality label
    :param seconds: wall time
    """

    path: str
    attempted: int
    successes: int
    written: int
    success_by_quality: dict[str, tuple[int, int]]
    seconds: float

    @property
    def success_rate(self) -> float:
        return self.successes / self.attempted


def generate_scripted_demos(
    task: str,
    num_episodes: int,
    out: str | os.PathLike[str],
    seed: int = 0,
    noise_levels: dict[str, float] | None = None,
    keep_failed: bool = False,
    max_steps: int | None = None,
    post_success_steps: int = 10,
    valid_fraction: float = 0.1,
    verbose: bool = False,
) -> GenerationResult:
    """Run ``num_episodes`` scripted episodes on a robomimic task and write them in the MH layout.

    Episode ``i`` uses the noise level ``list(noise_levels.values())[i % len(noise_levels)]`` and robosuite seed
    ``seed + i``. Only successful episodes are written (MH holds successful demos only) unless ``keep_failed``.

    :param task: ``lift`` or ``can``
    :param num_episodes: episodes to run
    :param out: output hdf5 path. Must not lie under an ``mh``/``ph`` directory: scripted data is never MH
    :param seed: base seed (object placement and noise)
    :param noise_levels: quality label -> noise standard deviation (default :data:`DEFAULT_NOISE_LEVELS`)
    :param keep_failed: also write failed episodes
    :param max_steps: time limit per episode (default: the task's limit in :data:`MAX_EPISODE_STEPS`)
    :param post_success_steps: steps recorded after the first success
    :param valid_fraction: fraction of demos in ``mask/valid``
    :param verbose: print one line per episode
    :raises ValueError: for an unsupported task, an MH-looking output path or when no episode can be written
    """
    if task not in _POLICIES:
        raise ValueError(
            f"no scripted controller for task {task!r}; available: {list(SCRIPTED_TASKS)} "
            "(square is not scripted: it needs a yaw-aligned grasp and insertion)"
        )
    if num_episodes <= 0:
        raise ValueError(f"num_episodes must be positive, got {num_episodes}")
    parts = os.path.normpath(os.fspath(out)).split(os.sep)
    if any(p in ("mh", "ph", "mg") for p in parts[:-1]):
        raise ValueError(
            f"refusing to write scripted demos to {os.fspath(out)!r}: a directory named mh/ph/mg would label "
            "synthetic scripted data as an official robomimic dataset; choose another path"
        )
    levels = dict(DEFAULT_NOISE_LEVELS if noise_levels is None else noise_levels)
    if not levels:
        raise ValueError("noise_levels must not be empty")
    labels = list(levels)
    limit = MAX_EPISODE_STEPS[task] if max_steps is None else int(max_steps)
    env_meta = standard_env_meta(task)
    start = time.perf_counter()
    env = make_robosuite_env(env_meta)
    policy = _POLICIES[task](env)
    rng = np.random.default_rng(seed)
    episodes: list[Episode] = []
    quality: list[str] = []
    by_quality = {label: [0, 0] for label in labels}
    successes = 0
    try:
        for i in range(num_episodes):
            label = labels[i % len(labels)]
            _seed_env(env, seed + i)
            ep = record_episode(env, policy, levels[label], rng, limit, post_success_steps)
            by_quality[label][1] += 1
            if ep.success:
                successes += 1
                by_quality[label][0] += 1
            if ep.success or keep_failed:
                episodes.append(ep)
                quality.append(label)
            if verbose:
                print(f"episode {i:4d} [{label:>6s} sigma={levels[label]:.2f}] success={ep.success} length={len(ep)}")
    finally:
        env.close()
    if not episodes:
        raise ValueError(f"none of the {num_episodes} scripted {task} episodes succeeded; nothing to write")
    info = {
        "task": task,
        "num_episodes": num_episodes,
        "seed": seed,
        "noise_levels": levels,
        "keep_failed": keep_failed,
        "max_steps": limit,
        "post_success_steps": post_success_steps,
    }
    write_robomimic_hdf5(out, episodes, env_meta, quality, valid_fraction, SCRIPTED_SOURCE, info)
    return GenerationResult(
        path=os.fspath(out),
        attempted=num_episodes,
        successes=successes,
        written=len(episodes),
        success_by_quality={k: (v[0], v[1]) for k, v in by_quality.items()},
        seconds=time.perf_counter() - start,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point (see the module docstring).

    :param argv: arguments (default ``sys.argv[1:]``)
    :return: exit status
    """
    parser = argparse.ArgumentParser(
        prog="python -m sb3_cfp.sources.robomimic",
        description="Write scripted (synthetic, not MH) robomimic demos in the MH hdf5 layout.",
    )
    parser.add_argument("--task", choices=SCRIPTED_TASKS, required=True)
    parser.add_argument("--episodes", type=int, default=50, help="episodes to run (default 50)")
    parser.add_argument("--out", required=True, help="output hdf5 file (not under an mh/ph directory)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--noise",
        type=float,
        nargs="+",
        default=None,
        help="noise std per quality level (default 0.05 0.2 0.5 = better okay worse)",
    )
    parser.add_argument("--keep-failed", action="store_true", help="also write failed episodes")
    parser.add_argument("--max-steps", type=int, default=None, help="time limit (default: the task's limit)")
    parser.add_argument("--verbose", action="store_true")
    args = parser.parse_args(argv)
    if args.noise is None:
        levels = None
    elif len(args.noise) == len(DEFAULT_NOISE_LEVELS):
        levels = dict(zip(DEFAULT_NOISE_LEVELS, args.noise))
    else:
        levels = {f"noise{i}": s for i, s in enumerate(args.noise)}
    result = generate_scripted_demos(
        args.task,
        args.episodes,
        args.out,
        seed=args.seed,
        noise_levels=levels,
        keep_failed=args.keep_failed,
        max_steps=args.max_steps,
        verbose=args.verbose,
    )
    per_quality = ", ".join(f"{k} {s}/{n}" for k, (s, n) in result.success_by_quality.items())
    print(
        f"{args.task}: success rate {result.successes}/{result.attempted} = {100 * result.success_rate:.1f}% "
        f"({per_quality}); wrote {result.written} scripted demos to {result.path} in {result.seconds:.1f} s"
    )
    return 0
