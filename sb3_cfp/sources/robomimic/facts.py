"""Facts about the Robomimic low-dim tasks: task names, env ids, time limits, observation keys, the data directory.

Everything the env, the loader, the scripted-demo generator and the RL Zoo tables need to know about Robomimic lives
here, once. This module imports neither robosuite nor h5py.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from sb3_cfp.datasets.core import DatasetError
from sb3_cfp.sources.data_dir import DataDirectory

DATA_DIR = DataDirectory(env_var="SB3_CFP_ROBOMIMIC_DIR", default="~/.robomimic")
"""Root under which ``<task>/<type>/low_dim_v15.hdf5`` files are looked for (the QC reference's location)."""

TASK_TO_ENV_NAME: dict[str, str] = {"lift": "Lift", "can": "PickPlaceCan", "square": "NutAssemblySquare"}
"""Robomimic task name -> robosuite environment name; the paper's three tasks, in the order of its tables."""

ENV_NAME_TO_TASK: dict[str, str] = {v: k for k, v in TASK_TO_ENV_NAME.items()}

TASKS: tuple[str, ...] = tuple(TASK_TO_ENV_NAME)
"""The tasks: ``lift``, ``can``, ``square``."""

MAX_EPISODE_STEPS: dict[str, int] = {"lift": 300, "can": 300, "square": 400}
"""Episode time limits of the reference code (``ColinQiyangLi/qc@envs/robomimic_utils.py``); the paper's table of
environments says 500 (:data:`PAPER_EPISODE_LENGTH`)."""

PAPER_EPISODE_LENGTH: int = 500
"""Episode length given for lift/can/square in the CFP paper's table of environments (robomimic's MH horizon)."""

DATASET_TYPES: tuple[str, ...] = ("mh", "ph")
"""Dataset types for which env ids are registered (``mg`` files load by name too)."""

PAPER_DATASET_TYPE: str = "mh"
"""The CFP paper uses the multi-human (MH) datasets."""

DEFAULT_OBS_KEYS: tuple[str, ...] = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object")
"""Observation keys concatenated into the flat observation, in this order (env and loader use the same order)."""

SOURCE_ATTR: str = "sb3_cfp_source"
"""Attribute of a file's ``data`` group that marks its origin."""

SCRIPTED_SOURCE: str = "scripted"
"""The :data:`SOURCE_ATTR` value of scripted (synthetic, not MH) demos; such files load only by path."""

SCRIPTED_GENERATE_COMMAND = (
    "python -m sb3_cfp.sources.robomimic --task lift --episodes 50 --out data/lift_scripted.hdf5"
)
"""How to make scripted demos (for error messages and docs)."""

_NAME_RE = re.compile(r"^(?P<task>[a-z_]+)-(?P<type>[a-z]+)-low_dim$")


def check_task(task: str) -> str:
    """Return ``task`` if it is a Robomimic task, else raise.

    :param task: ``lift``, ``can`` or ``square``
    :raises ValueError: naming the valid tasks
    """
    if task not in TASK_TO_ENV_NAME:
        raise ValueError(f"unknown robomimic task {task!r}; expected one of {sorted(TASK_TO_ENV_NAME)}")
    return task


def env_id(task: str, dataset_type: str = PAPER_DATASET_TYPE) -> str:
    """The registered gymnasium id (and dataset name) of a robomimic task, e.g. ``lift-mh-low_dim``.

    :param task: ``lift``, ``can`` or ``square``
    :param dataset_type: ``mh`` or ``ph``
    """
    return f"{check_task(task)}-{dataset_type}-low_dim"


def claims(name: str) -> bool:
    """Whether a dataset name is meant for the Robomimic loader: an hdf5 path or a ``<task>-<type>-low_dim`` name.

    :param name: a dataset name
    """
    return name.endswith((".hdf5", ".h5", "-low_dim"))


def parse_robomimic_name(name: str) -> tuple[str, str]:
    """Split ``<task>-<type>-low_dim`` into ``(task, type)``.

    :param name: e.g. ``lift-mh-low_dim``
    :raises DatasetError: when ``name`` is not of that form
    """
    match = _NAME_RE.match(name)
    if match is None:
        raise DatasetError(
            f"{name!r} is not a robomimic dataset name: expected '<task>-<type>-low_dim' (e.g. 'lift-mh-low_dim') "
            "or a path to an .hdf5 file"
        )
    return match["task"], match["type"]


def dataset_file_name(dataset_type: str) -> str:
    """The official file name of a dataset type (robomimic v1.5): ``low_dim_v15.hdf5``, ``mg``: ``low_dim_sparse_v15``.

    :param dataset_type: ``mh``, ``ph`` or ``mg``
    """
    return "low_dim_sparse_v15.hdf5" if dataset_type == "mg" else "low_dim_v15.hdf5"


def robomimic_path(name: str, dataset_dir: str | os.PathLike[str] | None = None) -> Path:
    """The file a robomimic name maps to: ``<root>/<task>/<type>/<official file name>``.

    :param name: e.g. ``lift-mh-low_dim``
    :param dataset_dir: root directory (default :data:`DATA_DIR`)
    """
    task, dataset_type = parse_robomimic_name(name)
    return DATA_DIR.resolve(dataset_dir) / task / dataset_type / dataset_file_name(dataset_type)
