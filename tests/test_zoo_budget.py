"""RL Zoo's ``-n`` scales every phase of a flow algorithm, and a run whose online phase makes no update is refused."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from stable_baselines3.common.save_util import load_from_zip_file

from sb3_cfp.zoo.budget import BudgetError, check_online_updates, scale_count, scale_phases

REPO = Path(__file__).resolve().parents[1]
SMOKE_ENV = "cube-double-play-singletask-v0"  # the `default` entry: 100 online steps, 40 offline, 20 warm-up


def test_scale_phases_scales_every_phase_and_keeps_explicit_keys() -> None:
    entry = {"n_timesteps": 1_000_000, "offline_steps": 1_000_000, "warmup_steps": 10_000, "learning_starts": 5000,
             "phase_log_interval": 5000, "batch_size": 256}  # fmt: skip
    scaled = scale_phases(entry, 200)
    assert scaled == {"n_timesteps": 200, "offline_steps": 200, "warmup_steps": 2, "learning_starts": 1,
                      "phase_log_interval": 1, "batch_size": 256}  # fmt: skip
    assert scale_phases(entry, 200, keep={"offline_steps"})["offline_steps"] == 1_000_000
    assert scale_phases({**entry, "warmup_steps": 0}, 200)["warmup_steps"] == 0  # an off phase stays off
    assert scale_count(3, 0.01) == 1 and scale_count(0, 10.0) == 0
    with pytest.raises(BudgetError, match="the entry's n_timesteps is None"):
        scale_phases({"offline_steps": 10}, 5)


def test_check_online_updates_names_the_settings() -> None:
    check_online_updates(201, 200, "run")
    with pytest.raises(BudgetError, match=r"run: 200 online steps with learning_starts 200 make no online update"):
        check_online_updates(200, 200, "run")


def _train(tmp_path: Path, data_dir: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "SB3_CFP_OGBENCH_DIR": str(data_dir), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    command = [sys.executable, "-m", "sb3_cfp.train", "--algo", "fql_cfp", "--env", SMOKE_ENV, "-f", str(tmp_path),
               "--eval-freq", "-1", "--num-threads", "1", "--seed", "0", *args]  # fmt: skip
    return subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=180)


def test_n_scales_the_offline_and_warmup_phases(tmp_path: Path, ogbench_data_dir: Path) -> None:
    proc = _train(tmp_path, ogbench_data_dir, "-n", "20")
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "Scaling every phase to -n 20: n_timesteps 100 -> 20, offline_steps 40 -> 8, warmup_steps 20 -> 4" in (
        proc.stdout
    )
    run = tmp_path / "fql_cfp" / f"{SMOKE_ENV}_1"
    data, _, _ = load_from_zip_file(run / f"{SMOKE_ENV}.zip")
    assert data is not None
    state = data["phase_state"]
    assert (state.offline_updates, state.warmup_updates, data["num_timesteps"]) == (8, 4, 20)
    assert data["_n_updates"] == 8 + 4 + 20  # learning_starts 0: every online step updates
    with open(run / SMOKE_ENV / "config.yml") as f:
        config = dict(yaml.unsafe_load(f))  # RL Zoo writes an OrderedDict
    assert (config["offline_steps"], config["warmup_steps"]) == (8, 4)  # the run directory records what ran


def test_n_without_an_online_update_is_refused(tmp_path: Path, ogbench_data_dir: Path) -> None:
    proc = _train(tmp_path, ogbench_data_dir, "-n", "10", "-params", "learning_starts:50")
    assert proc.returncode != 0
    assert "error: fql_cfp on cube-double-play-singletask-v0: 10 online steps with learning_starts 50 make no " \
           "online update" in proc.stderr  # fmt: skip
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("algo", ["fql_cfp", "qc", "qcfql_nstep_cfp"])
def test_n_200_on_a_paper_entry_makes_updates_in_every_phase(algo: str) -> None:
    from helpers import read_zoo_yaml

    entry = read_zoo_yaml(algo)["cube-double-play-singletask-task2-v0"]
    assert entry["learning_starts"] >= 200  # unscaled, -n 200 would make no online update
    scaled = scale_phases(entry, 200)
    check_online_updates(scaled["n_timesteps"], scaled["learning_starts"], algo)
    assert scaled["offline_steps"] == 200 and scaled.get("warmup_steps", 1) >= 1
