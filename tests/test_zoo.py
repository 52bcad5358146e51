"""RL Zoo integration: YAML configs vs the paper's tables, registration, samplers, phase checkpoints, and the real
``python -m sb3_cfp.train`` / ``python -m sb3_cfp.enjoy`` CLI end to end on the tiny OGBench data."""

from __future__ import annotations

import ast
import csv
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import pytest
import yaml
from stable_baselines3.common.save_util import load_from_pkl, load_from_zip_file
from synthetic import PointEnv, make_dataset

from sb3_cfp import ALGORITHMS

REPO = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO / "zoo_configs"
SMOKE_ENV = "cube-double-play-singletask-v0"  # an id without its own entry: RL Zoo picks `default`

# ----------------------------------------------------------------------------------------------------------------
# The paper's tables, transcribed from cfp-paper.tex independently of sb3_cfp/zoo/tables.py
# ----------------------------------------------------------------------------------------------------------------

# tab:task_specific_hyperparameters: Environment & Task & QC (N) O2O & CFP & FQL (alpha) O2O & CFP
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

# tab:cfp_warmup_steps: Environment & Task & QC-CFP & FQL-CFP & QCFQL-nstep-CFP & QCFQL-CFP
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

# tab:common_hyperparameters (+ h = 1 for FQL, which acts on single actions)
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
    return entry


def _read_yaml(algo: str) -> dict[str, Any]:
    with open(CONFIG_DIR / f"{algo}.yml") as f:
        return yaml.safe_load(f)


def _policy_kwargs(value: Any) -> dict[str, Any]:
    """RL Zoo evaluates a string ``policy_kwargs``; these only use ``dict(...)`` with literals."""
    if isinstance(value, dict):
        return value
    call = ast.parse(value, mode="eval").body
    assert isinstance(call, ast.Call) and getattr(call.func, "id", None) == "dict", value
    return {kw.arg: ast.literal_eval(kw.value) for kw in call.keywords}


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
            entry["policy_kwargs"] = _policy_kwargs(entry["policy_kwargs"])
        expected = expected_entry(algo, env_id)
        for key in sorted(set(entry) | set(expected)):
            if entry.get(key, "<missing>") != expected.get(key, "<missing>"):
                mismatches.append(f"{env_id}.{key}: yaml={entry.get(key, '<missing>')!r} paper={expected.get(key)!r}")
    return mismatches


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_yaml_matches_paper(algo: str) -> None:
    mismatches = paper_mismatches(algo, _read_yaml(algo))
    assert not mismatches, "\n".join(mismatches)


def test_all_cells_checked() -> None:
    checked = sum(1 for algo in ALGORITHMS for env_id in _read_yaml(algo) if env_id != "default")
    assert checked == 8 * 28


def test_paper_check_detects_wrong_values() -> None:
    """The comparison is not vacuous: a changed alpha / warm-up, a missing or extra key, a dropped task."""
    task = "puzzle-4x4-play-singletask-task3-v0"
    config = _read_yaml("qcfql_cfp")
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
    from sb3_cfp.datasets.ogbench import parse_ogbench_id, resolve_sparse

    for env_id in TASK_IDS:
        if "-play-" not in env_id:
            continue
        parsed = parse_ogbench_id(env_id)
        assert resolve_sparse(parsed, None) == env_id.startswith("scene-")
    entry = _read_yaml("fql_cfp")["scene-play-singletask-task2-v0"]
    assert entry["env_kwargs"] == {"sparse": True} and entry["dataset_kwargs"] == {"sparse": True}


def test_scene_env_has_sparse_wrapper() -> None:
    pytest.importorskip("ogbench")
    import gymnasium as gym

    from sb3_cfp.envs.wrappers import SparseRewardWrapper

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
        default = _read_yaml(algo)["default"]
        assert default["n_timesteps"] <= 1000 and default["offline_steps"] <= 100
        assert default.get("warmup_steps", 0) <= 100
        assert max(_policy_kwargs(default["policy_kwargs"])["net_arch"]) <= 64
        assert ("warmup_steps" in default) == algo.endswith("_cfp")


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_entries_build_the_algorithm(algo: str) -> None:
    """The constructor accepts the YAML keys (as RL Zoo passes them) and ends up with the paper's values."""
    config = _read_yaml(algo)
    for env_id in ("default", "puzzle-4x4-play-singletask-task3-v0"):
        kwargs = {k: v for k, v in config[env_id].items() if k not in ("n_timesteps", "env_kwargs")}
        kwargs["policy_kwargs"] = _policy_kwargs(kwargs["policy_kwargs"])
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


# ----------------------------------------------------------------------------------------------------------------
# Registration, samplers, CLI defaults
# ----------------------------------------------------------------------------------------------------------------


def test_register_zoo() -> None:
    import rl_zoo3
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

    from sb3_cfp.zoo import register_zoo
    from sb3_cfp.zoo.tables import ALGORITHM_KEYS

    assert sorted(ALGORITHM_KEYS) == sorted(ALGORITHMS)
    register_zoo()
    register_zoo()  # idempotent
    for key, cls in ALGORITHMS.items():
        assert rl_zoo3.ALGOS[key] is cls
        assert key in HYPERPARAMS_SAMPLER and key in HYPERPARAMS_CONVERTER
    assert "sac" in rl_zoo3.ALGOS


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_sampler(algo: str) -> None:
    from sb3_cfp.zoo.hyperparams_opt import (
        ALPHA_CHOICES,
        HYPERPARAMS_CONVERTER,
        HYPERPARAMS_SAMPLER,
        NUM_SAMPLES_CHOICES,
        WARMUP_STEPS_CHOICES,
    )

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    trial = study.ask()
    params = HYPERPARAMS_SAMPLER[algo](trial, 5, 1, {})
    base = algo.removesuffix("_cfp")
    expected_keys = {"learning_rate", "num_samples" if base == "qc" else "alpha"}
    if algo.endswith("_cfp"):
        expected_keys.add("warmup_steps")
        assert params["warmup_steps"] in WARMUP_STEPS_CHOICES
    assert set(params) == expected_keys
    assert 1e-5 <= params["learning_rate"] <= 1e-3
    if base == "qc":
        assert params["num_samples"] in NUM_SAMPLES_CHOICES
    else:
        assert params["alpha"] in ALPHA_CHOICES
    assert HYPERPARAMS_CONVERTER[algo](trial.params) == params
    # the sampled values are valid constructor arguments
    kwargs = {k: v for k, v in _read_yaml(algo)["default"].items() if k not in ("n_timesteps", "env_kwargs")}
    kwargs["policy_kwargs"] = _policy_kwargs(kwargs["policy_kwargs"])
    model = ALGORITHMS[algo](env=PointEnv(), dataset=make_dataset(2), **{**kwargs, **params})
    assert model.learning_rate == params["learning_rate"]


def test_cli_defaults() -> None:
    from sb3_cfp.train import with_flow_defaults

    args = with_flow_defaults(["--algo", "fql_cfp", "--env", "x", "--eval-freq", "7"])
    assert args[:4] == ["--eval-freq", "100000", "--eval-episodes", "50"]
    assert args[args.index("--conf-file") + 1] == str(CONFIG_DIR / "fql_cfp.yml")
    assert args[-2:] == ["--eval-freq", "7"]  # argparse keeps the last value: the user's
    assert with_flow_defaults(["--algo", "sac"]) == ["--algo", "sac"]
    assert with_flow_defaults(["--algo=qc"])[-1] == "--algo=qc"


def test_replay_buffer_path(tmp_path: Path) -> None:
    from sb3_cfp.zoo.exp_manager import replay_buffer_path

    (tmp_path / "rl_model_replay_buffer_300_steps.pkl").touch()
    assert replay_buffer_path(str(tmp_path / "rl_model_300_steps.zip")) == str(
        tmp_path / "rl_model_replay_buffer_300_steps.pkl"
    )
    assert replay_buffer_path(str(tmp_path / "rl_model_400_steps.zip")) is None
    assert replay_buffer_path(str(tmp_path / "env.zip")) is None
    (tmp_path / "replay_buffer.pkl").touch()
    assert replay_buffer_path(str(tmp_path / "env.zip")) == str(tmp_path / "replay_buffer.pkl")
    assert replay_buffer_path(str(tmp_path / "rl_model_offline_20_updates.zip")) is None


def test_close_last_online_episode() -> None:
    from sb3_cfp.zoo.exp_manager import close_last_online_episode

    model = ALGORITHMS["qcfql"](
        "MlpPolicy",
        env=PointEnv(),
        dataset=make_dataset(2),
        horizon=3,
        offline_steps=2,
        batch_size=8,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
    )
    buffer = model.replay_buffer
    assert not close_last_online_episode(buffer)  # empty
    model.learn(7)
    newest = buffer.pos - 1
    assert buffer.dones[newest, 0] == 0
    assert close_last_online_episode(buffer)
    assert buffer.dones[newest, 0] == 1 and buffer.timeouts[newest, 0] == 1
    assert buffer.online_masks()[newest, 0] == 1.0  # truncation: still bootstraps
    assert not close_last_online_episode(buffer)  # already closed


# ----------------------------------------------------------------------------------------------------------------
# Phase checkpoints (in process)
# ----------------------------------------------------------------------------------------------------------------


def test_zoo_phases_checkpoint_and_resume(tmp_path: Path) -> None:
    from sb3_cfp.zoo.callbacks import ZooPhases

    def make(**kwargs: Any):
        return ALGORITHMS["fql_cfp"](
            "MlpPolicy",
            env=PointEnv(),
            dataset=make_dataset(2),
            offline_steps=7,
            warmup_steps=5,
            batch_size=8,
            policy_kwargs=dict(net_arch=[8]),
            seed=0,
            **kwargs,
        )

    model = make()
    phases = ZooPhases(save_freq=3, save_path=str(tmp_path))
    model.learn(4, callback=[phases])
    names = [os.path.basename(p) for p in phases.saved]
    assert names == [
        "rl_model_offline_3_updates.zip",
        "rl_model_offline_6_updates.zip",
        "rl_model_offline_7_updates.zip",
        "rl_model_warmup_3_updates.zip",
        "rl_model_warmup_5_updates.zip",
    ]
    assert model.offline_updates == 7 and model.warmup_updates == 5 and model._n_updates == 7 + 5 + 4

    resumed = type(model).load(tmp_path / "rl_model_offline_3_updates.zip", env=PointEnv(), dataset=make_dataset(2))
    assert resumed.phase == "offline" and resumed.offline_updates == 3 and not resumed.critic_reset_done
    (tmp_path / "again").mkdir()
    again = ZooPhases(save_freq=3, save_path=str(tmp_path / "again"))
    resumed.learn(2, callback=[again])
    assert [os.path.basename(p) for p in again.saved][:2] == [
        "rl_model_offline_6_updates.zip",
        "rl_model_offline_7_updates.zip",
    ]
    assert resumed.offline_updates == 7 and resumed.warmup_updates == 5 and resumed._n_updates == 3 + 4 + 5 + 2

    warm = type(model).load(tmp_path / "rl_model_warmup_3_updates.zip", env=PointEnv(), dataset=make_dataset(2))
    assert warm.phase == "warmup" and warm.critic_reset_done
    warm.learn(1, callback=[ZooPhases()])
    assert warm.offline_updates == 7 and warm.warmup_updates == 5 and warm._n_updates == 7 + 5 + 1


def test_zoo_phases_warmup_override() -> None:
    from sb3_cfp.zoo.callbacks import ZooPhases

    model = ALGORITHMS["qcfql_cfp"](
        "MlpPolicy",
        env=PointEnv(),
        dataset=make_dataset(2),
        offline_steps=2,
        warmup_steps=50,
        batch_size=8,
        horizon=2,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
    )
    model.learn(2, callback=[ZooPhases(warmup_steps=3, q_loss=False)])
    assert model.warmup_updates == 3 and model.warmup_q_loss is False


# ----------------------------------------------------------------------------------------------------------------
# The real CLI, end to end (subprocesses)
# ----------------------------------------------------------------------------------------------------------------


def _cli(module: str, args: list[str], data_dir: Path, timeout: float = 120.0) -> str:
    env = {
        **os.environ,
        "SB3_CFP_OGBENCH_DIR": str(data_dir),
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }
    proc = subprocess.run(
        [sys.executable, "-m", module, *args, "--num-threads", "1"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"{module} {' '.join(args)} failed:\n{output[-4000:]}"
    return output


def _progress(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "progress.csv") as f:
        return list(csv.DictReader(f))


def _column(rows: list[dict[str, str]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if r.get(key)]


def _zip_data(path: Path) -> dict[str, Any]:
    data, _, _ = load_from_zip_file(path)
    assert data is not None
    return data


def _train(algo: str, log_dir: Path, data_dir: Path, *extra: str) -> str:
    return _cli("sb3_cfp.train", ["--algo", algo, "--env", SMOKE_ENV, "-f", str(log_dir), *extra], data_dir)


def test_cli_fql_cfp_train_checkpoint_continue_enjoy(tmp_path: Path, ogbench_data_dir: Path) -> None:
    """FQL_CFP: train with phase + online checkpoints, continue from a mid-offline checkpoint, enjoy."""
    logs = tmp_path / "logs"
    out = _train(
        "fql_cfp",
        logs,
        ogbench_data_dir,
        "-n",
        "100",
        "--eval-freq",
        "50",
        "--eval-episodes",
        "2",
        "--save-freq",
        "20",
        "--save-replay-buffer",
        "--seed",
        "0",
    )
    assert "Using 'default' hyperparameters" in out
    run = logs / "fql_cfp" / f"{SMOKE_ENV}_1"
    for name in (
        f"{SMOKE_ENV}.zip",
        f"{SMOKE_ENV}/config.yml",
        f"{SMOKE_ENV}/args.yml",
        "progress.csv",
        "evaluations.npz",
        "best_model.zip",
        "0.monitor.csv",
        "replay_buffer.pkl",
        "rl_model_offline_20_updates.zip",
        "rl_model_offline_40_updates.zip",
        "rl_model_warmup_20_updates.zip",
        "rl_model_100_steps.zip",
        "rl_model_replay_buffer_100_steps.pkl",
    ):
        assert (run / name).is_file(), name
    final = _zip_data(run / f"{SMOKE_ENV}.zip")
    assert (final["offline_updates"], final["warmup_updates"], final["num_timesteps"]) == (40, 20, 100)
    assert final["offline_done"] and final["warmup_done"]
    rows = _progress(run)
    assert _column(rows, "offline/updates") == [10, 20, 30, 40]
    assert _column(rows, "warmup/updates") == [10, 20]
    assert len(_column(rows, "warmup/q_mean")) == 2 and _column(rows, "train/q_mean")
    assert "offline/q_mean" not in rows[0]  # CFP: no critic offline
    success = _column(rows, "eval/success_rate")
    assert len(success) == 3 and all(0.0 <= s <= 1.0 for s in success)  # steps 0, 50, 100
    evaluations = np.load(run / "evaluations.npz")
    assert list(evaluations["timesteps"]) == [0, 50, 100] and evaluations["results"].shape == (3, 2)
    assert evaluations["successes"].shape == (3, 2)  # per-episode final is_success, the paper's metric
    assert set(evaluations["ep_lengths"].ravel()) == {50}  # the eval env has the YAML's env_kwargs

    # Continue from the checkpoint saved after 20 of the 40 offline updates.
    out = _train(
        "fql_cfp",
        logs,
        ogbench_data_dir,
        "-n",
        "50",
        "--eval-freq",
        "-1",
        "--seed",
        "1",
        "-i",
        str(run / "rl_model_offline_20_updates.zip"),
    )
    assert "Resuming in phase 'offline': offline updates 20/40" in out
    run2 = logs / "fql_cfp" / f"{SMOKE_ENV}_2"
    rows = _progress(run2)
    assert _column(rows, "offline/updates") == [30, 40]  # the first 20 are not redone
    assert _column(rows, "warmup/updates") == [10, 20]
    resumed = _zip_data(run2 / f"{SMOKE_ENV}.zip")
    assert (resumed["offline_updates"], resumed["warmup_updates"], resumed["num_timesteps"]) == (40, 20, 50)
    assert resumed["_n_updates"] == 20 + 20 + 20 + 50

    out = _cli(
        "sb3_cfp.enjoy",
        ["--algo", "fql_cfp", "--env", SMOKE_ENV, "-f", str(logs), "--exp-id", "2", "-n", "60", "--no-render"],
        ogbench_data_dir,
    )
    assert "Episode Length 50" in out and "Success rate" in out


def test_cli_qcfql_train_checkpoint_continue_enjoy(tmp_path: Path, ogbench_data_dir: Path) -> None:
    """QCFQL (chunked, O2O): -P and -tb, continue from an online checkpoint with its replay buffer under
    --vec-env subproc and a dataset_kwargs override, then enjoy the last checkpoint."""
    logs = tmp_path / "logs"
    _train(
        "qcfql",
        logs,
        ogbench_data_dir,
        "-n",
        "100",
        "--eval-freq",
        "50",
        "--eval-episodes",
        "2",
        "--save-freq",
        "50",
        "--save-replay-buffer",
        "--seed",
        "0",
        "-P",
        "-tb",
        str(tmp_path / "tb"),
    )
    run = logs / "qcfql" / f"{SMOKE_ENV}_1"
    rows = _progress(run)
    assert _column(rows, "offline/updates") == [10, 20, 30, 40]
    assert len(_column(rows, "offline/q_mean")) == 4 and _column(rows, "train/q_mean")
    assert "warmup/updates" not in rows[0]
    assert _column(rows, "eval/success_rate")
    assert any((tmp_path / "tb").rglob("events.out.tfevents.*"))
    checkpoint_buffer = load_from_pkl(run / "rl_model_replay_buffer_50_steps.pkl")
    assert checkpoint_buffer.offline_size == 400

    dataset_kwargs = f"dataset_kwargs:dict(dataset_dir='{ogbench_data_dir}')"
    out = _train(
        "qcfql",
        logs,
        ogbench_data_dir,
        "-n",
        "50",
        "--eval-freq",
        "-1",
        "--seed",
        "1",
        "-i",
        str(run / "rl_model_50_steps.zip"),
        "--save-replay-buffer",
        "--vec-env",
        "subproc",
        "--log-interval",
        "1",
        "-params",
        dataset_kwargs,
    )
    assert "Loading replay buffer" in out and "Resuming in phase 'online'" in out
    run2 = logs / "qcfql" / f"{SMOKE_ENV}_2"
    rows = _progress(run2)
    assert not _column(rows, "offline/updates") and _column(rows, "train/q_mean")
    buffer = load_from_pkl(run2 / "replay_buffer.pkl")
    assert buffer.pos == checkpoint_buffer.pos + 50  # online data kept, then extended
    assert buffer.dones[checkpoint_buffer.pos - 1, 0] == 1 and buffer.timeouts[checkpoint_buffer.pos - 1, 0] == 1
    resumed = _zip_data(run2 / f"{SMOKE_ENV}.zip")
    assert resumed["offline_updates"] == 40 and resumed["dataset_kwargs"] == {"dataset_dir": str(ogbench_data_dir)}

    out = _cli(
        "sb3_cfp.enjoy",
        [
            "--algo",
            "qcfql",
            "--env",
            SMOKE_ENV,
            "-f",
            str(logs),
            "--exp-id",
            "1",
            "--load-last-checkpoint",
            "-n",
            "60",
            "--no-render",
        ],
        ogbench_data_dir,
    )
    assert "rl_model_100_steps.zip" in out and "Episode Length 50" in out


@pytest.mark.slow  # ~10 s more; run with -m slow
def test_cli_optimize(tmp_path: Path, ogbench_data_dir: Path) -> None:
    """``-optimize`` runs trials with the registered sampler (O2O variant: no warm-up to sample)."""
    storage = tmp_path / "study.log"
    _train(
        "qcfql",
        tmp_path / "logs",
        ogbench_data_dir,
        "-n",
        "50",
        "-optimize",
        "--n-trials",
        "2",
        "--n-evaluations",
        "1",
        "--eval-episodes",
        "1",
        "--sampler",
        "random",
        "--pruner",
        "none",
        "--no-optim-plots",
        "--seed",
        "0",
        "--storage",
        str(storage),
        "--study-name",
        "zoo",
    )
    journal = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage)))
    trials = optuna.load_study(storage=journal, study_name="zoo").trials
    assert len(trials) == 2 and all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    assert all(set(t.params) == {"alpha", "learning_rate"} for t in trials)
