"""RL Zoo configs vs the paper's hyperparameter tables: an independent transcription, checked cell by cell."""

from __future__ import annotations

from typing import Any

import pytest
from helpers import CONFIG_DIR, PointEnv, make_dataset, read_zoo_yaml, zoo_policy_kwargs

from sb3_cfp import ALGORITHMS

# ----------------------------------------------------------------------------------------------------------------
# The paper's tables (Appendix "Experiment", Hyperparameters), transcribed independently of sb3_cfp/zoo/tables.py
# ----------------------------------------------------------------------------------------------------------------

# The task-specific hyperparameters table: Environment & Task & QC (N) O2O & CFP & FQL (alpha) O2O & CFP
#   & QCFQL-nstep (alpha) O2O & CFP & QCFQL (alpha) O2O & CFP
TAB_TASK_SPECIFIC = r"""
Cube Double & Task 1 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Double & Task 2 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Double & Task 3 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Double & Task 4 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Double & Task 5 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Triple & Task 1 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Triple & Task 2 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Triple & Task 3 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Triple & Task 4 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Triple & Task 5 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Quadruple & Task 1 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Quadruple & Task 2 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Quadruple & Task 3 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Quadruple & Task 4 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Cube Quadruple & Task 5 & 32 & 32 & 300 & 300 & 100 & 100 & 100 & 100
Puzzle 4x4 & Task 1 & 64 & 64 & 1000 & 1000 & 1000 & 1000 & 1000 & 1000
Puzzle 4x4 & Task 2 & 64 & 64 & 1000 & 1000 & 1000 & 1000 & 1000 & 1000
Puzzle 4x4 & Task 3 & 64 & 64 & 1000 & 1000 & 1000 & 100 & 1000 & 100
Puzzle 4x4 & Task 4 & 64 & 64 & 1000 & 1000 & 1000 & 1000 & 1000 & 1000
Puzzle 4x4 & Task 5 & 64 & 64 & 1000 & 1000 & 1000 & 1000 & 1000 & 1000
Scene & Task 1 & 32 & 32 & 300 & 300 & 300 & 300 & 300 & 300
Scene & Task 2 & 32 & 32 & 300 & 300 & 300 & 300 & 300 & 300
Scene & Task 3 & 32 & 32 & 300 & 300 & 300 & 300 & 300 & 300
Scene & Task 4 & 32 & 32 & 300 & 300 & 300 & 300 & 300 & 300
Scene & Task 5 & 32 & 32 & 300 & 300 & 300 & 300 & 300 & 300
Lift & -- & 16 & 16 & 10000 & 10000 & 10000 & 10000 & 10000 & 10000
Can & -- & 16 & 16 & 10000 & 10000 & 10000 & 10000 & 10000 & 10000
Square & -- & 16 & 16 & 10000 & 10000 & 10000 & 10000 & 10000 & 10000
"""
TASK_SPECIFIC_ORDER = ("qc", "qc_cfp", "fql", "fql_cfp", "qcfql_nstep", "qcfql_nstep_cfp", "qcfql", "qcfql_cfp")

# The CFP warm-up steps table: Environment & Task & QC-CFP & FQL-CFP & QCFQL-nstep-CFP & QCFQL-CFP
TAB_WARMUP = r"""
Cube Double & Task 1 & 10000 & 10000 & 10000 & 10000
Cube Double & Task 2 & 10000 & 10000 & 10000 & 10000
Cube Double & Task 3 & 10000 & 10000 & 10000 & 10000
Cube Double & Task 4 & 10000 & 10000 & 10000 & 10000
Cube Double & Task 5 & 10000 & 10000 & 10000 & 10000
Cube Triple & Task 1 & 10000 & 10000 & 10000 & 10000
Cube Triple & Task 2 & 10000 & 10000 & 10000 & 10000
Cube Triple & Task 3 & 10000 & 10000 & 10000 & 10000
Cube Triple & Task 4 & 10000 & 10000 & 10000 & 10000
Cube Triple & Task 5 & 10000 & 10000 & 0.1M & 10000
Cube Quadruple & Task 1 & 0.2M & 0.2M & 0.2M & 0.2M
Cube Quadruple & Task 2 & 0.2M & 0.2M & 0.2M & 0.2M
Cube Quadruple & Task 3 & 0.2M & 0.2M & 0.2M & 0.2M
Cube Quadruple & Task 4 & 0.2M & 0.2M & 0.2M & 0.2M
Cube Quadruple & Task 5 & 0.2M & 0.2M & 0.2M & 0.2M
Puzzle 4x4 & Task 1 & 10000 & 10000 & 10000 & 10000
Puzzle 4x4 & Task 2 & 10000 & 10000 & 10000 & 10000
Puzzle 4x4 & Task 3 & 50000 & 50000 & 50000 & 50000
Puzzle 4x4 & Task 4 & 10000 & 50000 & 10000 & 10000
Puzzle 4x4 & Task 5 & 10000 & 50000 & 10000 & 10000
Scene & Task 1 & 10000 & 30000 & 10000 & 10000
Scene & Task 2 & 10000 & 30000 & 10000 & 10000
Scene & Task 3 & 10000 & 30000 & 10000 & 10000
Scene & Task 4 & 10000 & 30000 & 10000 & 10000
Scene & Task 5 & 10000 & 30000 & 10000 & 10000
Lift & Task 1 & 10000 & 5000 & 10000 & 10000
Can & Task 1 & 10000 & 5000 & 10000 & 10000
Square & Task 1 & 10000 & 5000 & 10000 & 5000
"""
WARMUP_ORDER = ("qc_cfp", "fql_cfp", "qcfql_nstep_cfp", "qcfql_cfp")

# The common hyperparameters table (+ h = 1 for FQL, which acts on single actions)
COMMON = {
    "batch_size": 256,
    "gamma": 0.99,
    "learning_rate": 3e-4,
    "tau": 0.005,
    "offline_steps": 1_000_000,
    "n_timesteps": 1_000_000,  # online env steps
}
NET = {"net_arch": [512, 512, 512, 512], "n_critics": 2}
# Settings the paper does not give (docs/zoo.md): the QC reference's defaults
DESIGN = {
    "buffer_size": 1_000_000,
    "learning_starts": 5000,
    "train_freq": 1,
    "gradient_steps": 1,
    "q_agg": "mean",
    "phase_log_interval": 5000,
    "policy": "MlpPolicy",
}

ENVIRONMENTS = {
    "Cube Double": "cube-double",
    "Cube Triple": "cube-triple",
    "Cube Quadruple": "cube-quadruple",
    "Puzzle 4x4": "puzzle-4x4",
    "Scene": "scene",
    "Lift": "lift",
    "Can": "can",
    "Square": "square",
}


def _env_id(environment: str, task: str) -> str:
    name = ENVIRONMENTS[environment]
    if name in ("lift", "can", "square"):
        return f"{name}-mh-low_dim"
    return f"{name}-play-singletask-task{int(task.split()[1])}-v0"


def _number(cell: str) -> int:
    return int(float(cell[:-1]) * 1_000_000) if cell.endswith("M") else int(cell)


def _parse(table: str, columns: tuple[str, ...]) -> dict[str, dict[str, int]]:
    rows: dict[str, dict[str, int]] = {}
    for line in table.strip().splitlines():
        cells = [c.strip() for c in line.split("&")]
        assert len(cells) == 2 + len(columns), line
        rows[_env_id(cells[0], cells[1])] = {col: _number(c) for col, c in zip(columns, cells[2:])}
    return rows


PAPER_TASK_SPECIFIC = _parse(TAB_TASK_SPECIFIC, TASK_SPECIFIC_ORDER)
PAPER_WARMUP = _parse(TAB_WARMUP, WARMUP_ORDER)
TASK_IDS = list(PAPER_TASK_SPECIFIC)


def expected_entry(algo: str, env_id: str) -> dict[str, Any]:
    """The YAML entry the paper implies for one (algorithm, task) cell."""
    base = algo.removesuffix("_cfp")
    entry: dict[str, Any] = {**COMMON, **DESIGN, "policy_kwargs": NET}
    entry["horizon"] = 1 if base == "fql" else 5
    entry["flow_steps"] = 4 if base == "qcfql_nstep" else 10
    key = "num_samples" if base == "qc" else "alpha"
    entry[key] = PAPER_TASK_SPECIFIC[env_id][algo]
    if algo.endswith("_cfp"):
        entry["warmup_steps"] = PAPER_WARMUP[env_id][algo]
    if env_id.startswith("scene-"):
        entry["env_kwargs"] = {"sparse": True}
        entry["dataset_kwargs"] = {"sparse": True}
    if env_id.startswith("cube-quadruple-"):  # the 100M set: one shard at a time, as the QC reference
        entry["offline_shard_interval"] = 1000
    return entry


# ----------------------------------------------------------------------------------------------------------------
# YAML vs paper
# ----------------------------------------------------------------------------------------------------------------


def test_transcription_shape() -> None:
    assert len(TASK_IDS) == 28 and len(PAPER_WARMUP) == 28
    assert sorted(ALGORITHMS) == sorted(TASK_SPECIFIC_ORDER)
    # the two cells where CFP differs from O2O (puzzle-4x4 task 3)
    diff = [
        (t, a)
        for t in TASK_IDS
        for a in ("fql", "qc", "qcfql", "qcfql_nstep")
        if PAPER_TASK_SPECIFIC[t][a] != PAPER_TASK_SPECIFIC[t][a + "_cfp"]
    ]
    assert diff == [
        ("puzzle-4x4-play-singletask-task3-v0", "qcfql"),
        ("puzzle-4x4-play-singletask-task3-v0", "qcfql_nstep"),
    ]


def paper_mismatches(algo: str, config: dict[str, Any]) -> list[str]:
    """Every (task, key) where a parsed YAML config differs from the paper (missing and extra keys included)."""
    mismatches = [f"{env_id}: missing" for env_id in TASK_IDS if env_id not in config]
    mismatches += [f"{env_id}: not a paper task" for env_id in config if env_id not in {"default", *TASK_IDS}]
    for env_id in TASK_IDS:
        if env_id not in config:
            continue
        entry = dict(config[env_id])
        if "policy_kwargs" in entry:
            entry["policy_kwargs"] = zoo_policy_kwargs(entry["policy_kwargs"])
        expected = expected_entry(algo, env_id)
        for key in sorted(set(entry) | set(expected)):
            if entry.get(key, "<missing>") != expected.get(key, "<missing>"):
                mismatches.append(f"{env_id}.{key}: yaml={entry.get(key, '<missing>')!r} paper={expected.get(key)!r}")
    return mismatches


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_yaml_matches_paper(algo: str) -> None:
    mismatches = paper_mismatches(algo, read_zoo_yaml(algo))
    assert not mismatches, "\n".join(mismatches)


def test_all_cells_checked() -> None:
    checked = sum(1 for algo in ALGORITHMS for env_id in read_zoo_yaml(algo) if env_id != "default")
    assert checked == 8 * 28


def test_paper_check_detects_wrong_values() -> None:
    """The comparison is not vacuous: a changed alpha / warm-up, a missing or extra key, a dropped task."""
    task = "puzzle-4x4-play-singletask-task3-v0"
    config = read_zoo_yaml("qcfql_cfp")
    assert config[task]["alpha"] == 100 and config[task]["warmup_steps"] == 50_000
    bad = {**config, task: {**config[task], "alpha": 1000}}
    assert paper_mismatches("qcfql_cfp", bad) == [f"{task}.alpha: yaml=1000 paper=100"]
    bad = {**config, task: {k: v for k, v in config[task].items() if k != "warmup_steps"}}
    assert paper_mismatches("qcfql_cfp", bad) == [f"{task}.warmup_steps: yaml='<missing>' paper=50000"]
    bad = {**config, task: {**config[task], "policy_kwargs": "dict(net_arch=[256, 256], n_critics=2)"}}
    assert len(paper_mismatches("qcfql_cfp", bad)) == 1
    assert paper_mismatches("qcfql", config)  # O2O has alpha 1000 there and no warm-up
    bad = {k: v for k, v in config.items() if k != "lift-mh-low_dim"}
    assert paper_mismatches("qcfql_cfp", bad) == ["lift-mh-low_dim: missing"]


def test_yaml_files_are_generated_from_tables() -> None:
    from sb3_cfp.zoo.configs import read_config, stale_configs
    from sb3_cfp.zoo.tables import zoo_config

    assert stale_configs(CONFIG_DIR) == []
    for algo in ALGORITHMS:
        assert read_config(CONFIG_DIR / f"{algo}.yml") == zoo_config(algo)


def test_scene_sparse_in_env_and_data() -> None:
    """The paper's Scene is sparse; env and loader default to it (and the YAML says so); other domains dense."""
    from sb3_cfp.sources.ogbench.facts import parse_ogbench_id, resolve_sparse

    for env_id in TASK_IDS:
        if "-play-" not in env_id:
            continue
        parsed = parse_ogbench_id(env_id)
        assert resolve_sparse(parsed, None) == env_id.startswith("scene-")
    entry = read_zoo_yaml("fql_cfp")["scene-play-singletask-task2-v0"]
    assert entry["env_kwargs"] == {"sparse": True} and entry["dataset_kwargs"] == {"sparse": True}


def test_scene_env_has_sparse_wrapper() -> None:
    pytest.importorskip("ogbench")
    import gymnasium as gym

    from sb3_cfp.sources.wrappers import SparseRewardWrapper

    def wrappers(env: gym.Env) -> list[type]:
        out = []
        while isinstance(env, gym.Wrapper):
            out.append(type(env))
            env = env.env
        return out

    env = gym.make("scene-play-singletask-task2-v0")
    try:
        assert SparseRewardWrapper in wrappers(env)
    finally:
        env.close()


def test_default_entry_is_a_smoke_config() -> None:
    for algo in ALGORITHMS:
        default = read_zoo_yaml(algo)["default"]
        assert default["n_timesteps"] <= 1000 and default["offline_steps"] <= 100
        assert default.get("warmup_steps", 0) <= 100
        assert max(zoo_policy_kwargs(default["policy_kwargs"])["net_arch"]) <= 64
        assert ("warmup_steps" in default) == algo.endswith("_cfp")


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_entries_build_the_algorithm(algo: str) -> None:
    """The constructor accepts the YAML keys (as RL Zoo passes them) and ends up with the paper's values."""
    config = read_zoo_yaml(algo)
    for env_id in ("default", "puzzle-4x4-play-singletask-task3-v0"):
        kwargs = {k: v for k, v in config[env_id].items() if k not in ("n_timesteps", "env_kwargs")}
        kwargs["policy_kwargs"] = zoo_policy_kwargs(kwargs["policy_kwargs"])
        kwargs.pop("dataset_kwargs", None)
        model = ALGORITHMS[algo](env=PointEnv(), dataset=make_dataset(2), **kwargs)
        entry = config[env_id]
        assert model.horizon == entry["horizon"] and model.flow_steps == entry["flow_steps"]
        assert model.offline_steps == entry["offline_steps"] and model.batch_size == entry["batch_size"]
        assert model.warmup_steps == entry.get("warmup_steps", 0)
        if "alpha" in entry:
            assert model.alpha == entry["alpha"]
        else:
            assert model.num_samples == entry["num_samples"]
        assert model.policy.net_arch == kwargs["policy_kwargs"]["net_arch"]
