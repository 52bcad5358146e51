"""The paper's hyperparameter tables as data, and the RL Zoo entries built from them.

Three tables of the paper (Appendix "Experiment", section "Hyperparameters") are transcribed here, row by row:

- the common hyperparameters table -> :data:`COMMON_HYPERPARAMETERS`;
- the task-specific hyperparameters table (QC's N, the alpha of FQL / QCFQL-nstep / QCFQL, O2O and CFP columns)
  -> :data:`TASK_SPECIFIC_ROWS`;
- the CFP warm-up steps table -> :data:`WARMUP_STEPS_ROWS`.

Everything else comes from where it is defined: the algorithm keys from :mod:`sb3_cfp.registry`, the tasks and the
sparse domains from the sources' facts (:mod:`sb3_cfp.sources.ogbench.facts`, :mod:`sb3_cfp.sources.robomimic.facts`),
the chunk length and flow steps from the classes' defaults (checked against the common table in the tests). The
values the paper does not give are collected in :data:`DESIGN_HYPERPARAMETERS` and documented in ``docs/zoo.md``.

:func:`paper_hyperparams` turns one (algorithm, task) cell into an RL Zoo YAML entry; :func:`zoo_config` builds
the full YAML of a variant (the 28 tasks plus a ``default`` smoke entry). ``zoo_configs/*.yml`` are generated
from these functions (:mod:`sb3_cfp.zoo.configs`). This module imports neither rl_zoo3 nor optuna.
"""

from __future__ import annotations

from typing import Any

from sb3_cfp import registry
from sb3_cfp.sources.ogbench import facts as ogbench_facts
from sb3_cfp.sources.robomimic import facts as robomimic_facts

PAPER_TASKS: tuple[str, ...] = tuple(
    [ogbench_facts.task_id(d, t) for d in ogbench_facts.DOMAINS for t in ogbench_facts.TASKS]
    + [robomimic_facts.env_id(t) for t in robomimic_facts.TASKS]
)
"""The 28 env ids of the paper's tables, in the tables' row order."""

# ------------------------------------------------------------------------------------------------------------------
# The common hyperparameters table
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
"""The common hyperparameters table: flow integration steps T are 4 for QCFQL-nstep and 10 otherwise; the chunk
length h = 5 applies to the chunked algorithms (FQL acts on single actions, h = 1); N = 32 is QC's default,
overridden per task by the task-specific table."""

# ------------------------------------------------------------------------------------------------------------------
# The task-specific hyperparameters table
# columns: QC (N) O2O, QC (N) CFP, FQL (alpha) O2O, FQL (alpha) CFP, QCFQL-nstep (alpha) O2O, QCFQL-nstep (alpha) CFP,
#          QCFQL (alpha) O2O, QCFQL (alpha) CFP
# ------------------------------------------------------------------------------------------------------------------

TASK_SPECIFIC_FAMILIES: tuple[str, ...] = ("qc", "fql", "qcfql_nstep", "qcfql")
"""The table's column groups, in its order; each group has an O2O and a CFP column."""

TASK_SPECIFIC_COLUMNS: tuple[str, ...] = tuple(
    registry.sibling(family, paradigm).key for family in TASK_SPECIFIC_FAMILIES for paradigm in registry.PARADIGMS
)
"""The table's eight columns as algorithm keys."""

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
"""The task-specific hyperparameters table, one row per task (columns :data:`TASK_SPECIFIC_COLUMNS`)."""

# ------------------------------------------------------------------------------------------------------------------
# The CFP warm-up steps table
# columns: QC-CFP, FQL-CFP, QCFQL-nstep-CFP, QCFQL-CFP
# ------------------------------------------------------------------------------------------------------------------

WARMUP_STEPS_COLUMNS: tuple[str, ...] = tuple(registry.sibling(f, "cfp").key for f in TASK_SPECIFIC_FAMILIES)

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
"""The CFP warm-up steps table, one row per task (columns :data:`WARMUP_STEPS_COLUMNS`)."""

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
    "offline_shard_interval": 1_000,
}
"""Settings the paper leaves open, taken from the QC reference (``ColinQiyangLi/qc@main.py``): online capacity
1M (it holds every online step; the offline data are kept beside it), 5000 online steps before the first online
update (``--start_training``), one update per env step (UTD 1), ensemble mean in TD targets, logging every 5000
offline / warm-up updates (``--log_interval``), and, for the sharded 100M datasets, one shard in memory at a time,
the next one every 1000 offline updates, the last one kept online (``--dataset_replace_interval``)."""

SHARDED_DOMAINS: tuple[str, ...] = ("cube-quadruple",)
"""Domains for which the paper uses a sharded dataset (OGBench's 100M play set of Cube Quadruple)."""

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


def _check_task(env_id: str) -> str:
    if env_id not in TASK_SPECIFIC_ROWS:
        raise ValueError(f"{env_id!r} is not one of the paper's 28 tasks: {PAPER_TASKS}")
    return env_id


def task_specific_value(algo: str, env_id: str) -> dict[str, int]:
    """The per-task value of the task-specific table: ``{"num_samples": N}`` for QC, else ``{"alpha": alpha}``.

    :param algo: an RL Zoo key of :data:`sb3_cfp.registry.KEYS`
    :param env_id: one of :data:`PAPER_TASKS`
    """
    family = registry.entry(algo).family
    value = TASK_SPECIFIC_ROWS[_check_task(env_id)][TASK_SPECIFIC_COLUMNS.index(algo)]
    return {"num_samples": value} if family == "qc" else {"alpha": value}


def warmup_steps(algo: str, env_id: str) -> int | None:
    """The CFP warm-up steps of the warm-up steps table (None for an O2O variant, which has no warm-up).

    :param algo: an RL Zoo key of :data:`sb3_cfp.registry.KEYS`
    :param env_id: one of :data:`PAPER_TASKS`
    """
    if registry.entry(algo).paradigm != "cfp":
        return None
    return WARMUP_STEPS_ROWS[_check_task(env_id)][WARMUP_STEPS_COLUMNS.index(algo)]


def chunk_defaults(algo: str) -> dict[str, int]:
    """``horizon`` and ``flow_steps`` of a variant: the class defaults (the common table's h and T).

    :param algo: an RL Zoo key of :data:`sb3_cfp.registry.KEYS`
    """
    cls = registry.algorithm_class(algo)
    return {"horizon": cls.default_horizon, "flow_steps": cls.default_flow_steps}


def sparse_reward(env_id: str) -> bool:
    """Whether the paper uses the sparse reward on this task (the OGBench domains marked so: Scene).

    :param env_id: one of :data:`PAPER_TASKS`
    """
    _check_task(env_id)
    return ogbench_facts.claims(env_id) and ogbench_facts.parse_ogbench_id(env_id).spec.sparse_by_default


def paper_hyperparams(algo: str, env_id: str) -> dict[str, Any]:
    """The RL Zoo entry of one cell of the paper's tables (ordered as written to the YAML files).

    :param algo: an RL Zoo key of :data:`sb3_cfp.registry.KEYS`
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
        **chunk_defaults(algo),
        q_agg=DESIGN_HYPERPARAMETERS["q_agg"],
    )
    entry.update(task_specific_value(algo, env_id))
    entry["phase_log_interval"] = DESIGN_HYPERPARAMETERS["phase_log_interval"]
    if ogbench_facts.claims(env_id) and ogbench_facts.parse_ogbench_id(env_id).domain in SHARDED_DOMAINS:
        entry["offline_shard_interval"] = DESIGN_HYPERPARAMETERS["offline_shard_interval"]
    entry["policy_kwargs"] = PAPER_POLICY_KWARGS
    return entry


def smoke_hyperparams(algo: str) -> dict[str, Any]:
    """The ``default`` entry of a variant: seconds on CPU, used by the CI tests (see :data:`SMOKE_HYPERPARAMETERS`).

    :param algo: an RL Zoo key of :data:`sb3_cfp.registry.KEYS`
    """
    variant = registry.entry(algo)
    entry = dict(SMOKE_HYPERPARAMETERS)
    entry["env_kwargs"] = dict(SMOKE_HYPERPARAMETERS["env_kwargs"])
    ordered: dict[str, Any] = {}
    for key, value in entry.items():
        ordered[key] = value
        if key == "offline_steps" and variant.paradigm == "cfp":
            ordered["warmup_steps"] = SMOKE_WARMUP_STEPS
        if key == "gradient_steps":
            ordered.update(chunk_defaults(algo))
        if key == "q_agg":
            if variant.family == "qc":
                ordered["num_samples"] = SMOKE_NUM_SAMPLES
            else:
                ordered["alpha"] = SMOKE_ALPHA
    return ordered


def zoo_config(algo: str) -> dict[str, dict[str, Any]]:
    """The content of ``zoo_configs/<algo>.yml``: the ``default`` smoke entry, then the 28 paper tasks.

    :param algo: an RL Zoo key of :data:`sb3_cfp.registry.KEYS`
    """
    config: dict[str, dict[str, Any]] = {"default": smoke_hyperparams(algo)}
    for env_id in PAPER_TASKS:
        config[env_id] = paper_hyperparams(algo, env_id)
    return config
