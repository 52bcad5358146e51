"""OGBench singletask environments under the dataset-style ids, e.g. ``cube-double-play-singletask-task2-v0``.

:func:`make_ogbench_env` builds ogbench's ``<domain>-singletask-task<N>-v0`` env (TimeLimit of the ogbench
registration: cube-double 500, cube-triple / cube-quadruple 1000, scene 750, puzzle-4x4 500) and adds:

- **success timing** ``"post"`` by default: reward, ``terminated`` and ``info["success"]`` describe s_{t+1}, the
  behaviour of ogbench 1.1.x that QC and FQL (the references the paper builds on) ran with. ogbench >= 1.2 defaults
  to ``"pre"`` (they describe s_t, like the offline labels). See seohongpark/ogbench#34 and ``docs/ogbench.md``.
- the **sparse** transform (0 on full success, else -1), on by default for scene (the CFP paper) and for the
  ``<domain>-play-sparse-singletask-task<N>-v0`` ids;
- ``info["is_success"]`` (a copy of ``info["success"]``) for SB3's ``EvalCallback``.

:func:`register_ogbench_envs` registers every id with gymnasium through string entry points: registering imports
neither ogbench nor mujoco.
"""

from __future__ import annotations

import dataclasses
import os
import re
from typing import Any

import gymnasium

from sb3_cfp.envs.wrappers import IsSuccessWrapper, SparseRewardWrapper

TASKS: tuple[int, ...] = (1, 2, 3, 4, 5)
SUCCESS_TIMINGS: tuple[str, ...] = ("pre", "post")
DEFAULT_SUCCESS_TIMING = "post"
ENTRY_POINT = "sb3_cfp.envs.ogbench:make_ogbench_env"
SPARSE_BY_DEFAULT: frozenset[str] = frozenset({"scene"})
"""Domains with sparse rewards by default (the CFP paper: "we use the sparse-reward formulation for Scene")."""


@dataclasses.dataclass(frozen=True)
class OGBenchDomain:
    """Static facts about one OGBench manipulation domain's singletask env (checked against ogbench in the tests).

    :param name: domain name, e.g. ``"cube-double"``
    :param time_limit: ``max_episode_steps`` of the ogbench singletask registration
    :param default_task: the task of the id without ``-taskN``
    :param obs_dim: observation dimension
    """

    name: str
    time_limit: int
    default_task: int
    obs_dim: int


OGBENCH_DOMAINS: dict[str, OGBenchDomain] = {
    d.name: d
    for d in (
        OGBenchDomain("cube-double", 500, 2, 37),
        OGBenchDomain("cube-triple", 1000, 2, 46),
        OGBenchDomain("cube-quadruple", 1000, 2, 55),
        OGBenchDomain("puzzle-4x4", 500, 4, 83),
        OGBenchDomain("scene", 750, 2, 40),
    )
}

_DOMAIN_RE = "|".join(re.escape(d) for d in sorted(OGBENCH_DOMAINS, key=len, reverse=True))
_SINGLETASK_RE = re.compile(
    rf"^(?P<domain>{_DOMAIN_RE})-play(?P<sparse>-sparse)?-singletask(?:-task(?P<task>\d+))?-v0$"
)
# Names the CLI maps to a domain: the domain itself, the ogbench env / dataset names, and any singletask id.
_DOMAIN_NAME_RE = re.compile(
    rf"^(?P<domain>{_DOMAIN_RE})(?:-v0|-play-v0|(?:-play(?:-sparse)?)?-singletask(?:-task(?P<task>\d+))?-v0)?$"
)


@dataclasses.dataclass(frozen=True)
class OGBenchId:
    """A parsed dataset-style singletask id such as ``cube-double-play-singletask-task2-v0``.

    :param env_id: the id as given
    :param domain: the domain, e.g. ``"cube-double"``
    :param task: the task number, or ``None`` for the id without ``-taskN`` (ogbench's default task)
    :param sparse_marker: whether the id carries ``-play-sparse-`` (turns the sparse transform on)
    """

    env_id: str
    domain: str
    task: int | None
    sparse_marker: bool

    @property
    def spec(self) -> OGBenchDomain:
        return OGBENCH_DOMAINS[self.domain]

    @property
    def resolved_task(self) -> int:
        """The task number actually used (the domain's default when the id has no ``-taskN``)."""
        return self.spec.default_task if self.task is None else self.task

    @property
    def ogbench_env_id(self) -> str:
        """The ogbench gymnasium id, e.g. ``cube-double-singletask-task2-v0``."""
        suffix = "" if self.task is None else f"-task{self.task}"
        return f"{self.domain}-singletask{suffix}-v0"


def _valid_ids_hint() -> str:
    return (
        f"valid domains: {', '.join(OGBENCH_DOMAINS)}; tasks: {', '.join(f'task{t}' for t in TASKS)}; "
        "ids look like '<domain>-play-singletask-task<N>-v0' (also '<domain>-play-singletask-v0' for the default "
        "task and '<domain>-play-sparse-singletask-task<N>-v0' for sparse rewards)"
    )


def parse_ogbench_id(env_id: str) -> OGBenchId:
    """Parse a dataset-style OGBench singletask id.

    :param env_id: e.g. ``cube-double-play-singletask-task2-v0`` or ``scene-play-sparse-singletask-task1-v0``
    :raises ValueError: naming the id and listing the valid domains and tasks
    """
    match = _SINGLETASK_RE.match(env_id) if isinstance(env_id, str) else None
    task = int(match["task"]) if match and match["task"] is not None else None
    if match is None or (task is not None and task not in TASKS):
        hint = ""
        if isinstance(env_id, str) and (env_id.endswith(".npz") or os.sep in env_id):
            hint = " To load a specific file or shard directory, pass the env id and dataset_dir=<path>."
        raise ValueError(f"unknown OGBench singletask id {env_id!r}: {_valid_ids_hint()}.{hint}")
    return OGBenchId(env_id=env_id, domain=match["domain"], task=task, sparse_marker=match["sparse"] is not None)


def domain_of(name: str) -> str:
    """Map a domain name, an ogbench env/dataset name or a singletask id to its domain.

    :param name: e.g. ``cube-double``, ``cube-double-v0``, ``cube-double-play-v0`` or
        ``cube-double-play-singletask-task2-v0``
    :raises ValueError: when ``name`` belongs to no supported domain
    """
    match = _DOMAIN_NAME_RE.match(name) if isinstance(name, str) else None
    if match is None or (match["task"] is not None and int(match["task"]) not in TASKS):
        raise ValueError(f"unknown OGBench domain / env name {name!r}: {_valid_ids_hint()}")
    return match["domain"]


def resolve_sparse(parsed: OGBenchId, sparse: bool | None) -> bool:
    """Whether the sparse transform (0 on full success, else -1) applies.

    :param parsed: the parsed id
    :param sparse: ``None``: on for ``-sparse`` ids and for scene (the paper), off otherwise; a bool forces it
    :raises ValueError: for ``sparse=False`` with a ``-sparse`` id (contradictory)
    """
    if sparse is None:
        return parsed.sparse_marker or parsed.domain in SPARSE_BY_DEFAULT
    if not sparse and parsed.sparse_marker:
        raise ValueError(f"{parsed.env_id!r} is a sparse-reward id but sparse=False was passed")
    return bool(sparse)


def ogbench_env_ids(include_default_task: bool = True, include_sparse: bool = True) -> list[str]:
    """Every dataset-style singletask id this module provides.

    :param include_default_task: also the ``<domain>-play-singletask-v0`` ids (ogbench's default task)
    :param include_sparse: also the ``<domain>-play-sparse-singletask-...`` ids
    """
    task_suffixes = [f"-task{t}" for t in TASKS] + ([""] if include_default_task else [])
    kinds = ["play", "play-sparse"] if include_sparse else ["play"]
    return [
        f"{domain}-{kind}-singletask{suffix}-v0"
        for domain in OGBENCH_DOMAINS
        for kind in kinds
        for suffix in task_suffixes
    ]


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
    env = gymnasium.make(parsed.ogbench_env_id, **make_kwargs)
    if use_sparse:
        env = SparseRewardWrapper(env)
    return IsSuccessWrapper(env)


def register_ogbench_envs() -> None:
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
