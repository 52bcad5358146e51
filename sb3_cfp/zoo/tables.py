"""The paper's hyperparameter tables as data, and the RL Zoo entries built from them.

Three tables of ``cfp-paper.tex`` are transcribed here, row by row:

- ``tab:common_hyperparameters`` -> :data:`COMMON_HYPERPARAMETERS`;
- ``tab:task_specific_hyperparameters`` (QC's N, the alpha of FQL / QCFQL-nstep / QCFQL, O2O and CFP columns) ->
  :data:`TASK_SPECIFIC_ROWS`;
- ``tab:cfp_warmup_steps`` -> :data:`WARMUP_STEPS_ROWS`.

The paper does not give every constructor argument. The values chosen for the rest are collected in
:data:`DESIGN_HYPERPARAMETERS` and documented in ``docs/zoo.md``.

:func:`paper_hyperparams` turns one (algorithm, task) cell into an RL Zoo YAML entry; :func:`zoo_config` builds
the full YAML of a variant (the 28 tasks plus a ``default`` smoke entry). ``zoo_configs/*.yml`` are generated
from these functions (:mod:`sb3_cfp.zoo.configs`). This module imports neither rl_zoo3 nor torch.
"""

from __future__ import annotations

from typing import Any

ALGORITHM_KEYS: tuple[str, ...] = (
    "fql",
    "fql_cfp",
    "qc",
    "qc_cfp",
    "qcfql",
    "qcfql_cfp",
    "qcfql_nstep",
    "qcfql_nstep_cfp",
)
"""RL Zoo keys of the eight variants (the keys of :data:`sb3_cfp.ALGORITHMS`)."""

OGBENCH_DOMAINS: tuple[str, ...] = ("cube-double", "cube-triple", "cube-quadruple", "puzzle-4x4", "scene")
"""The five OGBench domains of the paper, in the tables' order."""

OGBENCH_TASKS: tuple[int, ...] = (1, 2, 3, 4, 5)
ROBOMIMIC_TASKS: tuple[str, ...] = ("lift", "can", "square")
"""The three Robomimic tasks of the paper (multi-human ``mh`` low-dim data), in the tables' order."""


def ogbench_task_id(domain: str, task: int) -> str:
    """Env id of an OGBench singletask (``cube-double-play-singletask-task2-v0``).

    :param domain: one of :data:`OGBENCH_DOMAINS`
    :param task: 1..5
    """
    return f"{domain}-play-singletask-task{task}-v0"


def robomimic_task_id(task: str) -> str:
    """Env id of a Robomimic task (``lift-mh-low_dim``).

    :param task: one of :data:`ROBOMIMIC_TASKS`
    """
    return f"{task}-mh-low_dim"


PAPER_TASKS: tuple[str, ...] = tuple(
    [ogbench_task_id(d, t) for d in OGBENCH_DOMAINS for t in OGBENCH_TASKS]
    + [robomimic_task_id(t) for t in ROBOMIMIC_TASKS]
)
"""The 28 env ids of the paper's tables, in the tables' row order."""

SPARSE_DOMAINS: frozenset[str] = frozenset({"scene"})
"""Domains the paper runs with the sparse reward ("Scene-sparse"); env and data both use it by default."""

# ------------------------------------------------------------------------------------------------------------------
# tab:common_hyperparameters
# ------------------------------------------------------------------------------------------------------------------

COMMON_HYPERPARAMETERS: dict[str, Any] = {
    "batch_size": 256,
    "gamma": 0.99,
    "optimizer": "Adam",
    "learning_rate": 3e-4,
    "tau": 5e-3,
    "n_critics": 2,
    "flow_steps": 10,
    "flow_steps_qcfql_nstep": 4,
    "horizon": 5,
    "offline_steps": 1_000_000,
    "online_steps": 1_000_000,
    "width": 512,
    "depth": 4,
    "num_samples": 32,
}
"""Table ``tab:common_hyperparameters``: flow integration steps T are 4 for QCFQL-nstep and 10 otherwise; the
chunk length h = 5 applies to the chunked algorithms (FQL acts on single actions, h = 1); N = 32 is QC's default,
overridden per task by ``tab:task_specific_hyperparameters``."""

# ------------------------------------------------------------------------------------------------------------------
# tab:task_specific_hyperparameters
# columns: QC (N) O2O, QC (N) CFP, FQL (alpha) O2O, FQL (alpha) CFP, QCFQL-nstep (alpha) O2O, QCFQL-nstep (alpha) CFP,
#          QCFQL (alpha) O2O, QCFQL (alpha) CFP
# ------------------------------------------------------------------------------------------------------------------

TASK_SPECIFIC_COLUMNS: tuple[str, ...] = (
    "qc",
    "qc_cfp",
    "fql",
    "fql_cfp",
    "qcfql_nstep",
    "qcfql_nstep_cfp",
    "qcfql",
    "qcfql_cfp",
)

TASK_SPECIFIC_ROWS: dict[str, tuple[int, int, int, int, int, int, int, int]] = {
    "cube-double-play-singletask-task1-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-double-play-singletask-task2-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-double-play-singletask-task3-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-double-play-singletask-task4-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-double-play-singletask-task5-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-triple-play-singletask-task1-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-triple-play-singletask-task2-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-triple-play-singletask-task3-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-triple-play-singletask-task4-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-triple-play-singletask-task5-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-quadruple-play-singletask-task1-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-quadruple-play-singletask-task2-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-quadruple-play-singletask-task3-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-quadruple-play-singletask-task4-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "cube-quadruple-play-singletask-task5-v0": (32, 32, 300, 300, 100, 100, 100, 100),
    "puzzle-4x4-play-singletask-task1-v0": (64, 64, 1000, 1000, 1000, 1000, 1000, 1000),
    "puzzle-4x4-play-singletask-task2-v0": (64, 64, 1000, 1000, 1000, 1000, 1000, 1000),
    "puzzle-4x4-play-singletask-task3-v0": (64, 64, 1000, 1000, 1000, 100, 1000, 100),
    "puzzle-4x4-play-singletask-task4-v0": (64, 64, 1000, 1000, 1000, 1000, 1000, 1000),
    "puzzle-4x4-play-singletask-task5-v0": (64, 64, 1000, 1000, 1000, 1000, 1000, 1000),
    "scene-play-singletask-task1-v0": (32, 32, 300, 300, 300, 300, 300, 300),
    "scene-play-singletask-task2-v0": (32, 32, 300, 300, 300, 300, 300, 300),
    "scene-play-singletask-task3-v0": (32, 32, 300, 300, 300, 300, 300, 300),
    "scene-play-singletask-task4-v0": (32, 32, 300, 300, 300, 300, 300, 300),
    "scene-play-singletask-task5-v0": (32, 32, 300, 300, 300, 300, 300, 300),
    "lift-mh-low_dim": (16, 16, 10000, 10000, 10000, 10000, 10000, 10000),
    "can-mh-low_dim": (16, 16, 10000, 10000, 10000, 10000, 10000, 10000),
    "square-mh-low_dim": (16, 16, 10000, 10000, 10000, 10000, 10000, 10000),
}
"""Table ``tab:task_specific_hyperparameters``, one row per task (columns :data:`TASK_SPECIFIC_COLUMNS`)."""

# ------------------------------------------------------------------------------------------------------------------
# tab:cfp_warmup_steps
# columns: QC-CFP, FQL-CFP, QCFQL-nstep-CFP, QCFQL-CFP
# ------------------------------------------------------------------------------------------------------------------

WARMUP_STEPS_COLUMNS: tuple[str, ...] = ("qc_cfp", "fql_cfp", "qcfql_nstep_cfp", "qcfql_cfp")

WARMUP_STEPS_ROWS: dict[str, tuple[int, int, int, int]] = {
    "cube-double-play-singletask-task1-v0": (10_000, 10_000, 10_000, 10_000),
    "cube-double-play-singletask-task2-v0": (10_000, 10_000, 10_000, 10_000),
    "cube-double-play-singletask-task3-v0": (10_000, 10_000, 10_000, 10_000),
    "cube-double-play-singletask-task4-v0": (10_000, 10_000, 10_000, 10_000),
    "cube-double-play-singletask-task5-v0": (10_000, 10_000, 10_000, 10_000),
    "cube-triple-play-singletask-task1-v0": (10_000, 10_000, 10_000, 10_000),
    "cube-triple-play-singletask-task2-v0": (10_000, 10_000, 10_000, 10_000),
    "cube-triple-play-singletask-task3-v0": (10_000, 10_000, 10_000, 10_000),
    "cube-triple-play-singletask-task4-v0": (10_000, 10_000, 10_000, 10_000),
    "cube-triple-play-singletask-task5-v0": (10_000, 10_000, 100_000, 10_000),
    "cube-quadruple-play-singletask-task1-v0": (200_000, 200_000, 200_000, 200_000),
    "cube-quadruple-play-singletask-task2-v0": (200_000, 200_000, 200_000, 200_000),
    "cube-quadruple-play-singletask-task3-v0": (200_000, 200_000, 200_000, 200_000),
    "cube-quadruple-play-singletask-task4-v0": (200_000, 200_000, 200_000, 200_000),
    "cube-quadruple-play-singletask-task5-v0": (200_000, 200_000, 200_000, 200_000),
    "puzzle-4x4-play-singletask-task1-v0": (10_000, 10_000, 10_000, 10_000),
    "puzzle-4x4-play-singletask-task2-v0": (10_000, 10_000, 10_000, 10_000),
    "puzzle-4x4-play-singletask-task3-v0": (50_000, 50_000, 50_000, 50_000),
    "puzzle-4x4-play-singletask-task4-v0": (10_000, 50_000, 10_000, 10_000),
    "puzzle-4x4-play-singletask-task5-v0": (10_000, 50_000, 10_000, 10_000),
    "scene-play-singletask-task1-v0": (10_000, 30_000, 10_000, 10_000),
    "scene-play-singletask-task2-v0": (10_000, 30_000, 10_000, 10_000),
    "scene-play-singletask-task3-v0": (10_000, 30_000, 10_000, 10_000),
    "scene-play-singletask-task4-v0": (10_000, 30_000, 10_000, 10_000),
    "scene-play-singletask-task5-v0": (10_000, 30_000, 10_000, 10_000),
    "lift-mh-low_dim": (10_000, 5_000, 10_000, 10_000),
    "can-mh-low_dim": (10_000, 5_000, 10_000, 10_000),
    "square-mh-low_dim": (10_000, 5_000, 10_000, 5_000),
}
"""Table ``tab:cfp_warmup_steps``, one row per task (columns :data:`WARMUP_STEPS_COLUMNS`)."""

# ------------------------------------------------------------------------------------------------------------------
# Values the paper does not give
# ------------------------------------------------------------------------------------------------------------------

DESIGN_HYPERPARAMETERS: dict[str, Any] = {
    "buffer_size": 1_000_000,
    "learning_starts": 5_000,
    "train_freq": 1,
    "gradient_steps": 1,
    "q_agg": "mean",
    "phase_log_interval": 5_000,
}
"""Settings the paper leaves open, taken from the QC reference (``ColinQiyangLi/qc@main.py``): online capacity
1M (it holds every online step; the offline data are kept beside it), 5000 online steps before the first online
update (``--start_training``), one update per env step (UTD 1), ensemble mean in TD targets, logging every 5000
offline / warm-up updates (``--log_interval``)."""

SMOKE_HYPERPARAMETERS: dict[str, Any] = {
    "n_timesteps": 100,
    "policy": "MlpPolicy",
    "env_kwargs": {"max_episode_steps": 50},
    "offline_steps": 40,
    "learning_rate": 3e-4,
    "batch_size": 32,
    "gamma": 0.99,
    "tau": 0.005,
    "buffer_size": 10_000,
    "learning_starts": 0,
    "train_freq": 1,
    "gradient_steps": 1,
    "q_agg": "mean",
    "phase_log_interval": 10,
    "policy_kwargs": "dict(net_arch=[32, 32], n_critics=2)",
}
"""The ``default`` entry: a run of a few seconds on CPU (tiny nets, 40 offline updates, 50-step episodes). RL Zoo
uses it for every env id without an entry of its own (e.g. ``cube-double-play-singletask-v0``)."""

SMOKE_WARMUP_STEPS = 20
SMOKE_ALPHA = 10
SMOKE_NUM_SAMPLES = 4

PAPER_POLICY_KWARGS = "dict(net_arch=[512, 512, 512, 512], n_critics=2)"
"""Network width 512 x depth 4 (actor and critic) and a 2-member critic ensemble, as an RL Zoo ``policy_kwargs``
string (evaluated by the Zoo)."""


def _check_algo(algo: str) -> str:
    if algo not in ALGORITHM_KEYS:
        raise ValueError(f"unknown algorithm {algo!r}; expected one of {ALGORITHM_KEYS}")
    return algo


def _check_task(env_id: str) -> str:
    if env_id not in TASK_SPECIFIC_ROWS:
        raise ValueError(f"{env_id!r} is not one of the paper's 28 tasks: {PAPER_TASKS}")
    return env_id


def is_cfp(algo: str) -> bool:
    """Whether ``algo`` is a Critic-Free Pretraining variant (``*_cfp``).

    :param algo: an RL Zoo key of :data:`ALGORITHM_KEYS`
    """
    return _check_algo(algo).endswith("_cfp")


def base_algorithm(algo: str) -> str:
    """The algorithm without its paradigm suffix: ``fql``, ``qc``, ``qcfql`` or ``qcfql_nstep``.

    :param algo: an RL Zoo key of :data:`ALGORITHM_KEYS`
    """
    return _check_algo(algo).removesuffix("_cfp")


def task_specific_value(algo: str, env_id: str) -> dict[str, int]:
    """The per-task value of ``tab:task_specific_hyperparameters``: ``{"num_samples": N}`` for QC, else
    ``{"alpha": alpha}``.

    :param algo: an RL Zoo key of :data:`ALGORITHM_KEYS`
    :param env_id: one of :data:`PAPER_TASKS`
    """
    value = TASK_SPECIFIC_ROWS[_check_task(env_id)][TASK_SPECIFIC_COLUMNS.index(_check_algo(algo))]
    return {"num_samples": value} if base_algorithm(algo) == "qc" else {"alpha": value}


def warmup_steps(algo: str, env_id: str) -> int | None:
    """The CFP warm-up steps of ``tab:cfp_warmup_steps`` (None for an O2O variant, which has no warm-up).

    :param algo: an RL Zoo key of :data:`ALGORITHM_KEYS`
    :param env_id: one of :data:`PAPER_TASKS`
    """
    if not is_cfp(algo):
        return None
    return WARMUP_STEPS_ROWS[_check_task(env_id)][WARMUP_STEPS_COLUMNS.index(algo)]


def horizon(algo: str) -> int:
    """Action chunk length: 1 for FQL (single actions), ``tab:common_hyperparameters``' h = 5 otherwise.

    :param algo: an RL Zoo key of :data:`ALGORITHM_KEYS`
    """
    return 1 if base_algorithm(algo) == "fql" else int(COMMON_HYPERPARAMETERS["horizon"])


def flow_steps(algo: str) -> int:
    """Flow integration steps T: 4 for QCFQL-nstep, 10 otherwise (``tab:common_hyperparameters``).

    :param algo: an RL Zoo key of :data:`ALGORITHM_KEYS`
    """
    key = "flow_steps_qcfql_nstep" if base_algorithm(algo) == "qcfql_nstep" else "flow_steps"
    return int(COMMON_HYPERPARAMETERS[key])


def sparse_reward(env_id: str) -> bool:
    """Whether the paper uses the sparse reward on this task (Scene only).

    :param env_id: one of :data:`PAPER_TASKS`
    """
    return _check_task(env_id).split("-play-")[0] in SPARSE_DOMAINS


def paper_hyperparams(algo: str, env_id: str) -> dict[str, Any]:
    """The RL Zoo entry of one cell of the paper's tables (ordered as written to the YAML files).

    :param algo: an RL Zoo key of :data:`ALGORITHM_KEYS`
    :param env_id: one of :data:`PAPER_TASKS`
    """
    common = COMMON_HYPERPARAMETERS
    entry: dict[str, Any] = {
        "n_timesteps": common["online_steps"],
        "policy": "MlpPolicy",
    }
    if sparse_reward(env_id):  # the defaults of env and loader already agree; stated here so the YAML says it
        entry["env_kwargs"] = {"sparse": True}
        entry["dataset_kwargs"] = {"sparse": True}
    entry["offline_steps"] = common["offline_steps"]
    steps = warmup_steps(algo, env_id)
    if steps is not None:
        entry["warmup_steps"] = steps
    entry.update(
        learning_rate=common["learning_rate"],
        batch_size=common["batch_size"],
        gamma=common["gamma"],
        tau=common["tau"],
        buffer_size=DESIGN_HYPERPARAMETERS["buffer_size"],
        learning_starts=DESIGN_HYPERPARAMETERS["learning_starts"],
        train_freq=DESIGN_HYPERPARAMETERS["train_freq"],
        gradient_steps=DESIGN_HYPERPARAMETERS["gradient_steps"],
        horizon=horizon(algo),
        flow_steps=flow_steps(algo),
        q_agg=DESIGN_HYPERPARAMETERS["q_agg"],
    )
    entry.update(task_specific_value(algo, env_id))
    entry["phase_log_interval"] = DESIGN_HYPERPARAMETERS["phase_log_interval"]
    entry["policy_kwargs"] = PAPER_POLICY_KWARGS
    return entry


def smoke_hyperparams(algo: str) -> dict[str, Any]:
    """The ``default`` entry of a variant: seconds on CPU, used by the CI tests (see :data:`SMOKE_HYPERPARAMETERS`).

    :param algo: an RL Zoo key of :data:`ALGORITHM_KEYS`
    """
    entry = dict(SMOKE_HYPERPARAMETERS)
    entry["env_kwargs"] = dict(SMOKE_HYPERPARAMETERS["env_kwargs"])
    ordered: dict[str, Any] = {}
    for key, value in entry.items():
        ordered[key] = value
        if key == "offline_steps" and is_cfp(algo):
            ordered["warmup_steps"] = SMOKE_WARMUP_STEPS
        if key == "gradient_steps":
            ordered["horizon"] = horizon(algo)
            ordered["flow_steps"] = flow_steps(algo)
        if key == "q_agg":
            if base_algorithm(algo) == "qc":
                ordered["num_samples"] = SMOKE_NUM_SAMPLES
            else:
                ordered["alpha"] = SMOKE_ALPHA
    return ordered


def zoo_config(algo: str) -> dict[str, dict[str, Any]]:
    """The content of ``zoo_configs/<algo>.yml``: the ``default`` smoke entry, then the 28 paper tasks.

    :param algo: an RL Zoo key of :data:`ALGORITHM_KEYS`
    """
    config: dict[str, dict[str, Any]] = {"default": smoke_hyperparams(algo)}
    for env_id in PAPER_TASKS:
        config[env_id] = paper_hyperparams(algo, env_id)
    return config
