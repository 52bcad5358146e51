"""A grid checks its envs and data before it starts a worker, counts failed jobs as failed in every summary line,
records the SHA-256 and size of the data each run trained on, and its report refuses to mix data versions."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from test_experiments import REPO, TASK, run_folders, tiny_grid, write_grid

from sb3_cfp.experiments import load_grid, run_grid
from sb3_cfp.experiments.__main__ import main
from sb3_cfp.experiments.preflight import PreflightError
from sb3_cfp.experiments.report import MixedDataError, write_report
from sb3_cfp.experiments.store import read_json


def test_missing_data_stop_the_grid_before_any_worker(ogbench_data_dir: Path, tmp_path: Path, capsys) -> None:
    spec = tiny_grid(ogbench_data_dir, envs=[TASK, "cube-double-play-singletask-task3-v0"])
    spec["overrides"]["dataset_kwargs"] = {"dataset_dir": str(tmp_path / "nowhere")}
    grid = load_grid(spec)
    with pytest.raises(PreflightError) as info:
        run_grid(grid, tmp_path / "res", backend="local", workers=2, printer=None)
    message = str(info.value)
    assert "pre-flight (nothing was started)" in message
    missing = tmp_path / "nowhere" / "cube-double-play-v0.npz"
    assert f"OGBench train file missing: {missing}" in message
    assert f"python -m sb3_cfp.sources.ogbench generate --env cube-double --workers 2 --out {missing.parent}" in message
    assert len(info.value.problems) == 2  # one per (env, dataset) pair: both tasks are named
    assert not (tmp_path / "res" / "runs").exists() and not (tmp_path / "res" / "pretrained").exists()
    # the command line: status 2 and the same message
    grid_file = write_grid(tmp_path / "g.yml", spec)
    assert main(["run", str(grid_file), "--out", str(tmp_path / "res2"), "--workers", "2"]) == 2
    assert "OGBench train file missing" in capsys.readouterr().err


def test_data_that_do_not_fit_the_env_are_named(ogbench_data_dir: Path, tmp_path: Path) -> None:
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql"], seeds=[0], algorithm_overrides={})
    spec["overrides"]["env_kwargs"] = {"max_episode_steps": 30, "no_such_option": 1}
    with pytest.raises(PreflightError, match=r"envs: 'cube-double-play-singletask-task2-v0' with env_kwargs .* cannot"):
        run_grid(load_grid(spec), tmp_path / "res", backend="serial", printer=None)


def test_a_failed_pretraining_counts_as_failed_everywhere(ogbench_data_dir: Path, tmp_path: Path, capsys) -> None:
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql", "qc"], seeds=[0])
    spec["algorithm_overrides"] = {"qc": {"num_samples": 0}}  # QC's constructor rejects it
    lines: list[str] = []
    summary = run_grid(load_grid(spec), tmp_path / "res", backend="serial", printer=lines.append)
    assert summary.pretrained == 1 and len(summary.pretrain_failed) == 1 and len(summary.failed) == 1
    assert "num_samples" in next(iter(summary.pretrain_failed.values()))
    assert "pretraining 1/2, 1 failed" in lines[-1] and "1 failed | pretraining" in lines[-1]
    progress = read_json(tmp_path / "res" / "progress.json")
    assert (progress["pretraining_done"], progress["pretraining_failed"]) == (1, 1)
    grid_file = write_grid(tmp_path / "g.yml", spec)
    assert main(["run", str(grid_file), "--out", str(tmp_path / "cli"), "--backend", "serial", "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "1 runs done, 0 finished before, 1 failed (1 offline phases run, 1 failed)" in captured.out
    assert "failed: pretraining " in captured.err


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_runs_record_their_data_and_the_report_refuses_mixed_data(ogbench_data_dir: Path, tmp_path: Path) -> None:
    spec = tiny_grid(ogbench_data_dir, seeds=[0])
    spec["overrides"]["n_timesteps"] = 10
    results = tmp_path / "res"
    assert run_grid(load_grid(spec), results, backend="serial", printer=None).done == 2
    train = ogbench_data_dir / "cube-double-play-v0.npz"
    expected = [{"path": str(train), "bytes": train.stat().st_size, "sha256": _sha256(train)}]
    for folder in run_folders(results):
        assert read_json(folder / "evaluations.json")["data"] == expected
        assert "demos" not in read_json(folder / "evaluations.json")  # play data say nothing of themselves
    pretrained = [read_json(p) for p in results.glob("pretrained/*/pretrain.json")]
    assert len(pretrained) == 2 and all(p["data"] == expected for p in pretrained)
    write_report(results, tmp_path / "report", reps=50)  # one version of the data: fine

    # another version of the data for one run (as if the file had been regenerated between runs)
    record_path = run_folders(results)[0] / "evaluations.json"
    record = read_json(record_path)
    record["data"] = [{**expected[0], "sha256": "f" * 64}]
    record_path.write_text(json.dumps(record))
    with pytest.raises(
        MixedDataError, match=rf"{TASK}: 2 versions of the data \(data ffffffffffff: .*--allow-mixed-data"
    ):
        write_report(results, tmp_path / "report", reps=50)
    assert main(["report", str(results), "--out", str(tmp_path / "r2"), "--reps", "50"]) == 2
    assert main(["report", str(results), "--out", str(tmp_path / "r2"), "--reps", "50", "--allow-mixed-data"]) == 0
    # a record without the field (written before runs kept it) beside one with it is mixed too
    del record["data"]
    record_path.write_text(json.dumps(record))
    with pytest.raises(MixedDataError, match="unrecorded data: "):
        write_report(results, tmp_path / "report", reps=50)


def test_a_run_refuses_a_pretrained_model_of_other_data(ogbench_data_dir: Path, tmp_path: Path) -> None:
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql_cfp"], seeds=[0], algorithm_overrides={})
    spec["overrides"]["warmup_steps"] = [2, 4]
    grid = load_grid(spec)
    results = tmp_path / "res"
    assert run_grid(grid, results, backend="serial", printer=None).done == 2
    [info_path] = results.glob("pretrained/*/pretrain.json")
    info = read_json(info_path)
    info["data"][0]["sha256"] = "0" * 64  # the offline phase saw other data than the files there now
    info_path.write_text(json.dumps(info))
    shutil.rmtree(run_folders(results)[0])
    summary = run_grid(grid, results, backend="serial", printer=None)
    [error] = summary.failed.values()
    assert "the data files differ from those its pretrained model" in error


def test_a_grid_refuses_to_add_runs_on_regenerated_data(ogbench_data_dir: Path, tmp_path: Path, capsys) -> None:
    data = tmp_path / "data"
    shutil.copytree(ogbench_data_dir, data)
    spec = tiny_grid(data, algorithms=["fql"], seeds=[0, 1], algorithm_overrides={})
    spec["overrides"]["n_timesteps"] = 10
    grid = load_grid(spec)
    results = tmp_path / "res"
    assert run_grid(grid, results, backend="serial", printer=None).done == 2
    # seed 1 is to be run again, and the train file was regenerated in the meantime (one value differs by 1e-15)
    shutil.rmtree(run_folders(results)[1])
    shutil.rmtree(results / "pretrained")  # its offline phase too (a kept one would refuse the new data itself)
    train = data / "cube-double-play-v0.npz"
    with np.load(train) as arrays:
        regenerated = {key: arrays[key].copy() for key in arrays.files}
    regenerated["qvel"][0, 0] += 1e-15
    np.savez_compressed(train, **regenerated)
    with pytest.raises(PreflightError, match=r"1 finished run\(s\) trained on other data files .*--allow-mixed-data"):
        run_grid(grid, results, backend="serial", printer=None)
    assert not run_folders(results)[1:]  # nothing was started
    grid_file = write_grid(tmp_path / "g.yml", spec)
    assert main(["run", str(grid_file), "--out", str(results), "--backend", "serial"]) == 2
    assert "trained on other data files" in capsys.readouterr().err
    lines: list[str] = []
    summary = run_grid(grid, results, backend="serial", printer=lines.append, allow_mixed_data=True)
    assert summary.done == 1 and any("warning: " in line and "--allow-mixed-data" in line for line in lines)
    with pytest.raises(MixedDataError):  # and the report still says so
        write_report(results, tmp_path / "report", reps=50)


COMMITTED = REPO / "docs" / "results"


def test_committed_records_without_data_still_report_byte_identically(tmp_path: Path) -> None:
    from sb3_cfp.experiments.report import MixedDataError, load_results, refuse_mixed_data

    for records in sorted(COMMITTED.glob("*/records/*")):
        declared = records.parents[1] / "plateau.json"
        if declared.is_file() and "data versions" in json.loads(declared.read_text()):
            with pytest.raises(MixedDataError):  # the report lists its data versions, and they are really several
                refuse_mixed_data(load_results(records))
            continue
        refuse_mixed_data(load_results(records))  # one version per task (unrecorded in the older records)
    write_report(COMMITTED / "cube" / "records" / "cpu_study_cube", tmp_path / "cube")
    for name in ("report.md", "per_task.tex", "aggregates.tex"):
        assert (tmp_path / "cube" / name).read_bytes() == (COMMITTED / "cube" / name).read_bytes(), name


def test_runs_record_what_their_data_said_they_were(ogbench_data_dir: Path, tmp_path: Path) -> None:
    data = tmp_path / "demos"
    shutil.copytree(ogbench_data_dir, data)
    meta = {"train_episodes": 2, "kind": "task-directed demonstrations (synthetic)"}
    (data / "demos.json").write_text(json.dumps(meta))
    spec = tiny_grid(data, seeds=[0])
    spec["algorithms"] = ["fql"]
    del spec["algorithm_overrides"]
    results = tmp_path / "res"
    assert run_grid(load_grid(spec), results, backend="serial", printer=None).done == 1
    (folder,) = run_folders(results)
    assert read_json(folder / "evaluations.json")["demos"] == meta
    shutil.rmtree(data)  # the report reads the record, not the data folder
    write_report(results, tmp_path / "report", reps=50)
    assert json.loads((tmp_path / "report" / "report.json").read_text())["data_labels"] == {
        TASK: "2 task-directed demos (synthetic)"
    }
