"""The update-rate benchmark runs end to end at a tiny size and records what its numbers need (machine, FLOPs)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_updates_per_second_writes_rates_ratio_flops_and_machine(tmp_path: Path) -> None:
    out = tmp_path / "rates.json"
    command = [sys.executable, str(ROOT / "benchmarks" / "updates_per_second.py"), "--algos", "fql", "--modes", "fp32"]
    command += ["--width", "16", "--depth", "1", "--batch", "8", "--windows", "2", "--window-seconds", "0.05"]
    command += ["--warmup", "1", "--out", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "CFP/O2O cost ratio" in done.stdout and "FLOP model" in done.stdout
    record = json.loads(out.read_text())
    machine = record["machine"]
    assert {"cpu_model", "torch_cpu_capability", "hardware_bf16_flags", "bf16_emulated"} <= set(machine)
    assert record["torch_threads"] == 1
    assert set(record["compile_cache"]) == {"warm_at_start", "files_at_start"}
    assert record["results"]["fql"]["warmup_s"]["fp32"]["o2o"] > 0
    row = record["results"]["fql"]["modes"]["fp32"]
    assert len(row["o2o"]["windows"]) == 2 and row["o2o"]["median"] > 0 and row["cfp"]["median"] > 0
    assert row["cfp_over_o2o_cost"] == row["o2o"]["median"] / row["cfp"]["median"]
    flops = record["results"]["fql"]["flops"]
    assert 0 < flops["cfp"] < flops["o2o"]  # the CFP update has no critic work


@pytest.mark.slow
def test_first_compiled_update_times_a_cold_then_a_warm_process(tmp_path: Path) -> None:
    out = tmp_path / "first.json"
    command = [sys.executable, str(ROOT / "benchmarks" / "first_compiled_update.py"), "--width", "16", "--depth", "1"]
    command += ["--batch", "8", "--processes", "2", "--cache-dir", str(tmp_path / "cache"), "--out", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    runs = json.loads(out.read_text())["runs"]
    assert [run["cache_files_at_start"] == 0 for run in runs] == [True, False]  # cold, then warm
    assert all(run["to_first_update_s"] >= run["first_update_s"] > 0 for run in runs)


def test_precision_curves_replot_draws_every_setup_at_150_dpi(tmp_path: Path) -> None:
    curves = {setup: {"bc_flow_loss": [1.0, 0.5], "seconds": [1.0]} for setup in ("fp32", "bf16-compile")}
    record = {"args": {"algo": "fql", "env": "toy", "log_every": "250"}, "curves": curves}
    (tmp_path / "curves.json").write_text(json.dumps(record))
    command = [sys.executable, str(ROOT / "benchmarks" / "precision_curves.py"), "--out", str(tmp_path), "--replot"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    from PIL import Image

    with Image.open(tmp_path / "curves.png") as image:
        assert round(image.info["dpi"][0]) == 150
