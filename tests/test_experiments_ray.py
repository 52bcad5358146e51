"""The Ray backend: the tiny grid (one seed) on a local 2-CPU Ray instance, then its report and a re-run that skips
it all."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_experiments import TASK, check_record, run_folders, snapshot, tiny_grid

from sb3_cfp.experiments import load_grid, run_grid, write_report
from sb3_cfp.experiments.store import read_json

pytest.importorskip("ray")


def test_tiny_grid_on_a_local_ray_instance(ogbench_data_dir: Path, tmp_path: Path) -> None:
    grid = load_grid(tiny_grid(ogbench_data_dir, seeds=[0]))
    lines: list[str] = []
    summary = run_grid(grid, tmp_path / "res", backend="ray", workers=2, printer=lines.append)
    assert (summary.done, summary.skipped, summary.pretrained, summary.failed) == (2, 0, 2, {})
    assert "on the ray backend (2 workers)" in lines[0]
    records = {}
    for folder in run_folders(tmp_path / "res"):
        record = check_record(folder, "cfp" if "/fql_cfp/" in folder.as_posix() else "o2o")
        records[record["run_id"]] = record
        attempt = read_json(folder / "status.json")["attempts"][0]
        assert attempt["torch_threads"] == 1 and attempt["omp_num_threads"] == "1" and attempt["pid"] > 0
    report = write_report(tmp_path / "res", tmp_path / "report", reps=200)
    for algo in ("fql", "fql_cfp"):
        runs = [r for r in records.values() if r["algo"] == algo]
        final = np.mean([r["evaluations"][-1]["success_rate"] for r in runs])
        assert report["per_task"][TASK][algo]["online"]["mean"] == pytest.approx(final)
    before = snapshot(tmp_path / "res" / "runs")
    again = run_grid(grid, tmp_path / "res", backend="ray", workers=2, printer=None)
    assert (again.done, again.skipped) == (0, 2)
    assert snapshot(tmp_path / "res" / "runs") == before
