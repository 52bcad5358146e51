"""Facts about the OGBench manipulation domains: ids, domains, tasks, sparse rules and the data directory.

Everything the env factory, the loader, the generator and the RL Zoo tables need to know about OGBench lives here,
once. This module imports neither ogbench nor mujoco.

Ids are the dataset-style singletask ids of the references, ``<domain>-play-singletask-task<N>-v0`` (``-singletask-v0``
for ogbench's default task; ``-play-sparse-`` for the sparse reward).
"""

from __future__ import annotations

import dataclasses
import os
import re

from sb3_cfp.sources.data_dir import DataDirectory

DATA_DIR = DataDirectory(env_var="SB3_CFP_OGBENCH_DIR", default="~/.ogbench/data")
"""Where the ``<domain>-play-v0.npz`` files are looked for (ogbench's own default location)."""

OFFICIAL_DATA_URL = "https://rail.eecs.berkeley.edu/datasets/ogbench"
"""Where the official files can be fetched by hand (nothing here downloads)."""

TASKS: tuple[int, ...] = (1, 2, 3, 4, 5)
"""The singletask tasks of every domain."""

SPLITS: tuple[str, ...] = ("train", "val")
"""The splits of the 'play' data: ``<domain>-play-v0.npz`` and ``<domain>-play-v0-val.npz``."""

SUCCESS_TIMINGS: tuple[str, ...] = ("pre", "post")
DEFAULT_SUCCESS_TIMING = "post"
"""Online reward/termination describe s_{t+1}, the behaviour of ogbench 1.1.x that the references ran with."""


@dataclasses.dataclass(frozen=True)
class Domain:
    """One OGBench manipulation domain: its singletask env and its 'play' data (checked against ogbench in the tests).

    :param name: domain name, e.g. ``"cube-double"``
    :param time_limit: ``max_episode_steps`` of the ogbench singletask registration
    :param default_task: the task of the id without ``-taskN``
    :param obs_dim: observation dimension
    :param num_episodes: upstream number of 'play' train episodes
    :param p_stack_range: ``(low, high)`` of the per-episode uniform stacking probability of the play oracles;
        ``None``: the upstream constant 0.5 (scene; unused by puzzle)
    :param qpos_dim: ``len(qpos)`` (the ``qpos`` key of the files)
    :param qvel_dim: ``len(qvel)``
    :param num_buttons: width of ``button_states`` (0: the files have no such key)
    :param sparse_by_default: the CFP paper uses the sparse reward here ("we use the sparse-reward formulation for
        Scene"); env and loader then default to it
    """

    name: str
    time_limit: int
    default_task: int
    obs_dim: int
    num_episodes: int
    p_stack_range: tuple[float, float] | None
    qpos_dim: int
    qvel_dim: int
    num_buttons: int
    sparse_by_default: bool = False

    @property
    def dataset_name(self) -> str:
        """Upstream dataset name, e.g. ``cube-double-play-v0``."""
        return f"{self.name}-play-v0"

    @property
    def train_file_name(self) -> str:
        return f"{self.dataset_name}.npz"

    @property
    def val_file_name(self) -> str:
        return f"{self.dataset_name}-val.npz"

    @property
    def has_button_states(self) -> bool:
        return self.num_buttons > 0


DOMAINS: dict[str, Domain] = {
    d.name: d
    for d in (
        Domain("cube-double", 500, 2, 37, 1000, (0.0, 0.25), 28, 26, 0),
        Domain("cube-triple", 1000, 2, 46, 3000, (0.05, 0.35), 35, 32, 0),
        Domain("cube-quadruple", 1000, 2, 55, 5000, (0.1, 0.5), 42, 38, 0),
        Domain("puzzle-4x4", 500, 4, 83, 1000, None, 30, 30, 16),
        Domain("scene", 750, 2, 40, 1000, None, 25, 24, 2, sparse_by_default=True),
    )
}
"""The five domains of the CFP paper, in the order of its tables."""

CUBE_DOMAINS: tuple[str, ...] = tuple(name for name in DOMAINS if name.startswith("cube-"))
"""The domains the cube oracle can demonstrate."""

_DOMAIN_RE = "|".join(re.escape(d) for d in sorted(DOMAINS, key=len, reverse=True))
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
    def spec(self) -> Domain:
        return DOMAINS[self.domain]

    @property
    def resolved_task(self) -> int:
        """The task number actually used (the domain's default when the id has no ``-taskN``)."""
        return self.spec.default_task if self.task is None else self.task

    @property
    def ogbench_env_id(self) -> str:
        """The ogbench gymnasium id, e.g. ``cube-double-singletask-task2-v0``."""
        suffix = "" if self.task is None else f"-task{self.task}"
        return f"{self.domain}-singletask{suffix}-v0"


def valid_ids_hint() -> str:
    """One sentence listing the valid domains, tasks and id forms (for error messages)."""
    return (
        f"valid domains: {', '.join(DOMAINS)}; tasks: {', '.join(f'task{t}' for t in TASKS)}; "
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
        raise ValueError(f"unknown OGBench singletask id {env_id!r}: {valid_ids_hint()}.{hint}")
    return OGBenchId(env_id=env_id, domain=match["domain"], task=task, sparse_marker=match["sparse"] is not None)


def claims(name: str) -> bool:
    """Whether a dataset name is meant for the OGBench loader (any singletask id, valid or not).

    :param name: a dataset name
    """
    return "-singletask" in name


def domain_of(name: str) -> str:
    """Map a domain name, an ogbench env/dataset name or a singletask id to its domain.

    :param name: e.g. ``cube-double``, ``cube-double-v0``, ``cube-double-play-v0`` or
        ``cube-double-play-singletask-task2-v0``
    :raises ValueError: when ``name`` belongs to no supported domain
    """
    match = _DOMAIN_NAME_RE.match(name) if isinstance(name, str) else None
    if match is None or (match["task"] is not None and int(match["task"]) not in TASKS):
        raise ValueError(f"unknown OGBench domain / env name {name!r}: {valid_ids_hint()}")
    return match["domain"]


def resolve_sparse(parsed: OGBenchId, sparse: bool | None) -> bool:
    """Whether the sparse transform (0 on full success, else -1) applies.

    :param parsed: the parsed id
    :param sparse: ``None``: on for ``-sparse`` ids and for the paper's sparse domains (scene), off otherwise; a bool
        forces it
    :raises ValueError: for ``sparse=False`` with a ``-sparse`` id (contradictory)
    """
    if sparse is None:
        return parsed.sparse_marker or parsed.spec.sparse_by_default
    if not sparse and parsed.sparse_marker:
        raise ValueError(f"{parsed.env_id!r} is a sparse-reward id but sparse=False was passed")
    return bool(sparse)


def task_id(domain: str, task: int) -> str:
    """The singletask id of a domain and task, e.g. ``cube-double-play-singletask-task2-v0``.

    :param domain: one of :data:`DOMAINS`
    :param task: one of :data:`TASKS`
    """
    return parse_ogbench_id(f"{domain}-play-singletask-task{task}-v0").env_id


def ogbench_env_ids(include_default_task: bool = True, include_sparse: bool = True) -> list[str]:
    """Every dataset-style singletask id this source provides.

    :param include_default_task: also the ``<domain>-play-singletask-v0`` ids (ogbench's default task)
    :param include_sparse: also the ``<domain>-play-sparse-singletask-...`` ids
    """
    task_suffixes = [f"-task{t}" for t in TASKS] + ([""] if include_default_task else [])
    kinds = ["play", "play-sparse"] if include_sparse else ["play"]
    return [
        f"{domain}-{kind}-singletask{suffix}-v0" for domain in DOMAINS for kind in kinds for suffix in task_suffixes
    ]
