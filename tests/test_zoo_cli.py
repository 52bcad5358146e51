"""The real ``python -m sb3_cfp.train`` / ``python -m sb3_cfp.enjoy`` CLI end to end on the tiny OGBench data."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import pytest
import torch as th
from stable_baselines3.common.save_util import load_from_pkl, load_from_zip_file

REPO = Path(__file__).resolve().parents[1]
SMOKE_ENV = "cube-double-play-singletask-v0"  # an id without its own entry: RL Zoo picks `default`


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
        "checkpoints/0-offline-000000000020/model.zip",
        "checkpoints/0-offline-000000000040/model.zip",
        "checkpoints/1-warmup-000000000020/model.zip",
        "rl_model_100_steps.zip",
        "rl_model_replay_buffer_100_steps.pkl",
    ):
        assert (run / name).is_file(), name
    final = _zip_data(run / f"{SMOKE_ENV}.zip")
    state = final["phase_state"]
    assert (state.offline_updates, state.warmup_updates, final["num_timesteps"]) == (40, 20, 100)
    assert state.phase == "online" and state.critic_reset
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
        str(run / "checkpoints/0-offline-000000000020/model.zip"),
    )
    assert "Resuming in phase 'offline': offline updates 20/40" in out
    run2 = logs / "fql_cfp" / f"{SMOKE_ENV}_2"
    rows = _progress(run2)
    assert _column(rows, "offline/updates") == [30, 40]  # the first 20 are not redone
    assert _column(rows, "warmup/updates") == [10, 20]
    resumed = _zip_data(run2 / f"{SMOKE_ENV}.zip")
    state = resumed["phase_state"]
    assert (state.offline_updates, state.warmup_updates, resumed["num_timesteps"]) == (40, 20, 50)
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
    assert resumed["phase_state"].offline_updates == 40
    assert resumed["offline_data"].kwargs == {"dataset_dir": str(ogbench_data_dir)}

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


def _cli_env(data_dir: Path) -> dict[str, str]:
    return {
        **os.environ,
        "SB3_CFP_OGBENCH_DIR": str(data_dir),
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
    }


def _train_and_kill(args: list[str], data_dir: Path, run_dir: Path, pattern: str, timeout: float = 120) -> Path:
    """Start ``sb3_cfp.train``, SIGKILL it once a checkpoint matching ``pattern`` is in ``run_dir``; return it."""
    cmd = [sys.executable, "-m", "sb3_cfp.train", *args, "--num-threads", "1"]
    process = subprocess.Popen(cmd, cwd=REPO, env=_cli_env(data_dir), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + timeout
    while time.time() < deadline:
        found = sorted(run_dir.glob(pattern)) if run_dir.is_dir() else []
        if found:
            process.send_signal(signal.SIGKILL)
            process.wait()
            return found[-1]
        if process.poll() is not None:
            raise AssertionError(f"the run ended before {pattern}: {process.stderr.read().decode()[-3000:]}")
        time.sleep(0.002)
    process.kill()
    raise AssertionError(f"no {pattern} after {timeout} s")


def test_cli_resume_with_i_after_sigkill_is_bit_identical(tmp_path: Path, ogbench_data_dir: Path) -> None:
    """A Zoo run killed in its offline phase and again in its warm-up, continued each time with ``-i`` from its
    newest phase checkpoint, ends with the parameters of the uninterrupted run (RL Zoo's ``--seed`` fixed)."""
    common = ["--algo", "fql_cfp", "--env", SMOKE_ENV, "-n", "20", "--eval-freq", "-1", "--save-freq", "5"]
    # -params keeps the default entry's 40 + 20 phase updates, which -n 20 would otherwise scale to 8 + 4
    common += ["--seed", "3", "-params", "phase_log_interval:5", "offline_steps:40", "warmup_steps:20"]
    straight = tmp_path / "straight"
    _cli("sb3_cfp.train", [*common, "-f", str(straight)], ogbench_data_dir)
    logs = tmp_path / "killed"
    run = logs / "fql_cfp" / f"{SMOKE_ENV}_1"
    first = _train_and_kill([*common, "-f", str(logs)], ogbench_data_dir, run, "checkpoints/0-offline-*/model.zip")
    run2 = logs / "fql_cfp" / f"{SMOKE_ENV}_2"
    second = _train_and_kill(
        [*common, "-f", str(logs), "-i", str(first)], ogbench_data_dir, run2, "checkpoints/1-warmup-*/model.zip"
    )
    assert "offline" in first.parent.name and "warmup" in second.parent.name
    _cli("sb3_cfp.train", [*common, "-f", str(logs), "-i", str(second)], ogbench_data_dir)
    import sb3_cfp

    a = sb3_cfp.load(straight / "fql_cfp" / f"{SMOKE_ENV}_1" / f"{SMOKE_ENV}.zip")
    b = sb3_cfp.load(logs / "fql_cfp" / f"{SMOKE_ENV}_3" / f"{SMOKE_ENV}.zip")
    assert (a.offline_updates, a.warmup_updates, a.num_timesteps) == (b.offline_updates, b.warmup_updates, 20)
    for (name, x), (_, y) in zip(a.policy.state_dict().items(), b.policy.state_dict().items()):
        assert th.equal(x, y), name
