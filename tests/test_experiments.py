"""Grids end to end on the tiny OGBench data: local pool, shared pretraining, resume, failures, SIGKILL + re-run."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
import yaml

from sb3_cfp.experiments.__main__ import main
from sb3_cfp.experiments.store import read_json

TASK = "cube-double-play-singletask-task2-v0"
REPO = Path(__file__).resolve().parents[1]


def tiny_grid(data_dir: Path, **changes: Any) -> dict[str, Any]:
    """2 algorithms x 1 task x 2 seeds, 16 x 16 networks, a handful of steps, 2 evaluation episodes."""
    spec: dict[str, Any] = {
        "name": "tiny",
        "algorithms": ["fql", "fql_cfp"],
        "envs": [TASK],
        "seeds": 2,
        "overrides": {
            "offline_steps": 6,
            "n_timesteps": 20,
            "learning_starts": 0,
            "batch_size": 16,
            "policy_kwargs": {"net_arch": [16, 16]},
            "env_kwargs": {"max_episode_steps": 30},
            "dataset_kwargs": {"dataset_dir": str(data_dir)},
            "phase_log_interval": 3,
        },
        "algorithm_overrides": {"fql_cfp": {"warmup_steps": 4}},
        "evaluation": {"episodes": 2, "every": 10},
        "checkpoint_every": 5,
    }
    spec.update(changes)
    return spec


def write_grid(path: Path, spec: dict[str, Any]) -> Path:
    path.write_text(yaml.safe_dump(spec))
    return path


def run_folders(root: Path) -> list[Path]:
    return sorted(p.parent for p in (root / "runs").rglob("config.json"))


def status_of(folder: Path) -> str | None:
    path = folder / "status.json"
    return read_json(path)["status"] if path.is_file() else None


def snapshot(folder: Path) -> dict[str, tuple[int, bytes]]:
    return {str(p): (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(folder.rglob("*")) if p.is_file()}


def records_of(folder: Path) -> dict[str, tuple[int, bytes]]:
    """:func:`snapshot` of a finished run without its ``checkpoints/`` (which a killed driver may leave behind, and
    the next driver removes)."""
    return {k: v for k, v in snapshot(folder).items() if "checkpoints" not in Path(k).relative_to(folder).parts}


def policy_state(path: Path) -> dict[str, th.Tensor]:
    with zipfile.ZipFile(path) as archive:
        return th.load(io.BytesIO(archive.read("policy.pth")), weights_only=False)


def same_state(a: dict[str, th.Tensor], b: dict[str, th.Tensor]) -> bool:
    return a.keys() == b.keys() and all(th.equal(a[k], b[k]) for k in a)


def check_record(folder: Path, paradigm: str) -> dict[str, Any]:
    record = read_json(folder / "evaluations.json")
    assert record["status"] == "done" and record["paradigm"] == paradigm
    phases = [(e["phase"], e["online_steps"]) for e in record["evaluations"]]
    head = [("offline", 0)] + ([("warmup", 0)] if paradigm == "cfp" else [])
    assert phases == head + [("online", 10), ("online", 20)]
    assert all(e["episodes"] == 2 and len(e["successes"]) == 2 for e in record["evaluations"])
    compute = record["compute"]
    assert compute["offline"]["updates"] == 6 and compute["online"]["env_steps"] == 20
    assert compute["online"]["updates"] == 20 and compute["evaluation"]["count"] == len(phases)
    assert compute.get("warmup", {}).get("updates", 0) == (4 if paradigm == "cfp" else 0)
    assert list(folder.glob("progress*.csv")) and (folder / "model.zip").is_file()
    assert not (folder / "checkpoints").exists()
    return record


def test_tiny_grid_local_pool_run_report_and_rerun(ogbench_data_dir: Path, tmp_path: Path, capsys) -> None:
    grid_file = write_grid(tmp_path / "tiny.yml", tiny_grid(ogbench_data_dir))
    results, report_dir = tmp_path / "results", tmp_path / "report"
    assert main(["run", str(grid_file), "--out", str(results), "--workers", "2"]) == 0
    assert "4 runs done, 0 finished before, 0 failed (4 offline phases run)" in capsys.readouterr().out
    folders = run_folders(results)
    assert len(folders) == 4
    records = {
        f.relative_to(results / "runs").as_posix(): check_record(f, "cfp" if "_cfp" in str(f) else "o2o")
        for f in folders
    }
    for folder in folders:  # each run in one worker process, with one torch thread and one BLAS thread
        attempt = read_json(folder / "status.json")["attempts"][0]
        assert attempt["torch_threads"] == 1 and attempt["openblas_num_threads"] == "1"
    assert len({read_json(f / "status.json")["attempts"][0]["pid"] for f in folders}) <= 2  # the pool's 2 workers
    progress = read_json(results / "progress.json")
    assert progress["runs_done"] == 4 and progress["runs_failed"] == 0 and progress["jobs_running"] == 0

    assert main(["report", str(results), "--out", str(report_dir), "--n-bootstrap", "200"]) == 0
    report = read_json(report_dir / "report.json")
    for algo in ("fql", "fql_cfp"):
        runs = [r for k, r in records.items() if k.startswith(f"{algo}/")]
        entry = report["per_task"][TASK][algo]
        assert entry["offline"]["mean"] == pytest.approx(np.mean([r["evaluations"][0]["success_rate"] for r in runs]))
        assert entry["online"]["mean"] == pytest.approx(np.mean([r["evaluations"][-1]["success_rate"] for r in runs]))
        assert report["curves"][TASK][algo]["steps"] == [0, 10, 20]
        assert report["compute"]["methods"][algo]["offline_updates"] == 12
    assert (report_dir / "report.md").is_file() and (report_dir / "per_task.tex").is_file()

    before = snapshot(results / "runs")
    assert main(["run", str(grid_file), "--out", str(results), "--workers", "2"]) == 0
    assert "0 runs done, 4 finished before, 0 failed (0 offline phases run)" in capsys.readouterr().out
    assert snapshot(results / "runs") == before


def test_a_failing_run_is_recorded_and_does_not_stop_the_grid(ogbench_data_dir: Path, tmp_path: Path) -> None:
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql", "qc"], seeds=[0])
    spec["algorithm_overrides"] = {"qc": {"num_samples": 0}}  # QC's constructor rejects it
    grid_file = write_grid(tmp_path / "g.yml", spec)
    assert main(["run", str(grid_file), "--out", str(tmp_path / "res"), "--backend", "serial", "--verbose", "0"]) == 1
    qc = tmp_path / "res" / "runs" / "qc" / TASK / "default" / "seed0"
    status = read_json(qc / "status.json")
    assert status["status"] == "failed" and "num_samples" in status["error"]
    pretrained = [read_json(p) for p in (tmp_path / "res" / "pretrained").glob("*/pretrain.json")]
    assert sorted(p["status"] for p in pretrained) == ["done", "failed"]
    assert any("num_samples" in p["attempts"][-1].get("traceback", "") for p in pretrained)
    check_record(tmp_path / "res" / "runs" / "fql" / TASK / "default" / "seed0", "o2o")


def test_a_zero_update_warmup_reuses_the_offline_evaluation(ogbench_data_dir: Path, tmp_path: Path) -> None:
    """Unless the policy acts with its critic (QC): the reset critic then changes the behaviour."""
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql_cfp", "qc_cfp"], seeds=[0])
    spec["algorithm_overrides"] = {"fql_cfp": {"warmup_steps": 0}, "qc_cfp": {"warmup_steps": 0, "num_samples": 4}}
    grid_file = write_grid(tmp_path / "g.yml", spec)
    assert main(["run", str(grid_file), "--out", str(tmp_path / "res"), "--backend", "serial", "--verbose", "0"]) == 0
    for algo, reused in (("fql_cfp", True), ("qc_cfp", False)):
        record = read_json(tmp_path / "res" / "runs" / algo / TASK / "default" / "seed0" / "evaluations.json")
        offline, warmup = record["evaluations"][:2]
        assert warmup["phase"] == "warmup" and warmup["warmup_updates"] == 0
        assert ("reused_from" in warmup) is reused
        if reused:
            assert warmup["successes"] == offline["successes"] and warmup["eval_wall_s"] == 0.0
        assert record["compute"]["evaluation"]["count"] == len(record["evaluations"]) - reused


def test_the_eta_counts_each_kind_of_job_and_skips_pretraining_already_on_disk(tmp_path: Path) -> None:
    """Ten runs whose pretrained models are already there: the ten pretraining jobs will be skipped and must not
    count as work left (the old estimate counted them as whole runs: 2.5x too long here)."""
    import json
    import time

    from sb3_cfp.experiments.runner import Job, Progress

    def folder(name: str, state: str | None, started: float = 0.0) -> dict[str, Any]:
        path = tmp_path / name
        path.mkdir(parents=True)
        if state is not None:
            status = {"status": state, "attempts": [{"started": started, "status": state}]}
            (path / ("pretrain.json" if name.startswith("p") else "status.json")).write_text(json.dumps(status))
        return {"dir": str(path)}

    jobs = [Job(f"pretrain/{k}", "pretrain", folder(f"p{k}", "done")) for k in range(10)]
    jobs += [Job(f"run/{k}", "run", folder(f"r{k}", None), depends_on=f"pretrain/{k}") for k in range(10)]
    progress = Progress(tmp_path, "g", 10, 0, jobs, parallelism=2, printer=None)
    assert progress.counts()["eta_s"] is None  # nothing finished yet: no estimate
    for k in range(4):
        progress.results[f"pretrain/{k}"] = {"job_id": f"pretrain/{k}", "status": "done", "skipped": True}
    progress.results["run/0"] = {"job_id": "run/0", "status": "done", "wall_s": 1000.0}
    progress.results["run/1"] = {"job_id": "run/1", "status": "done", "wall_s": 1200.0}
    # runs 2 and 3 have been running for 600 s; runs 4..9 wait; pretraining 4..9 is on disk already
    for k in (2, 3):
        (tmp_path / f"r{k}" / "status.json").write_text(
            json.dumps({"status": "running", "attempts": [{"started": time.time() - 600, "status": "running"}]})
        )
    progress.start = time.time() - 1200
    eta = progress.counts()["eta_s"]
    assert eta == pytest.approx((2 * (1100 - 600) + 6 * 1100) / 2, abs=5)
    # a pretraining job that still has to run counts as the mean pretraining job (here: none finished, the mean job)
    (tmp_path / "p9" / "pretrain.json").unlink()
    assert progress.counts()["eta_s"] == pytest.approx(eta + 1100 / 2, abs=5)
