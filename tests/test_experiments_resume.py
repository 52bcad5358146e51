"""Shared pretraining (bit-identical to own pretraining), resume from checkpoints, and SIGKILL mid-grid + re-run."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from PIL import Image
from test_experiments import (
    REPO,
    TASK,
    check_record,
    policy_state,
    records_of,
    run_folders,
    same_state,
    status_of,
    tiny_grid,
    write_grid,
)

from sb3_cfp.experiments import load_grid, run_grid
from sb3_cfp.experiments.plateau import write_plateau_report
from sb3_cfp.experiments.report import write_report
from sb3_cfp.experiments.store import read_json


def test_shared_pretraining_is_bit_identical_to_own_pretraining(ogbench_data_dir: Path, tmp_path: Path) -> None:
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql_cfp"], seeds=[3], algorithm_overrides={})
    spec["overrides"]["warmup_steps"] = [2, 4]
    shared = run_grid(load_grid(spec), tmp_path / "shared", backend="serial", printer=None)
    own = run_grid(load_grid({**spec, "reuse_pretrained": False}), tmp_path / "own", backend="serial", printer=None)
    assert (shared.done, shared.pretrained, own.done, own.pretrained) == (2, 1, 2, 0)
    pretrained = list((tmp_path / "shared" / "pretrained").iterdir())
    assert len(pretrained) == 1  # the two warm-up settings ran the offline phase once
    info = read_json(pretrained[0] / "pretrain.json")
    assert info["status"] == "done" and info["shared_by"] == 2 and len(info["attempts"]) == 1
    assert info["compute"]["offline"]["updates"] == 6
    assert not (tmp_path / "own" / "pretrained").exists()
    for label in ("warmup_steps=2", "warmup_steps=4"):
        a = tmp_path / "shared" / "runs" / "fql_cfp" / TASK / label / "seed3"
        b = tmp_path / "own" / "runs" / "fql_cfp" / TASK / label / "seed3"
        ra, rb = read_json(a / "evaluations.json"), read_json(b / "evaluations.json")
        assert ra["compute"]["offline"]["computed_in"] == f"pretrained/{pretrained[0].name}"
        assert ra["pretrained"] == {
            "key": pretrained[0].name,
            "dir": f"pretrained/{pretrained[0].name}",
            "shared_by": 2,
        }
        assert rb["compute"]["offline"]["computed_in"] == "this run" and rb["pretrained"] is None
        assert read_json(a / "config.json")["reuses_pretrained"] is True
        assert [e["returns"] for e in ra["evaluations"]] == [e["returns"] for e in rb["evaluations"]]
        assert same_state(policy_state(a / "model.zip"), policy_state(b / "model.zip"))
    # the two settings did diverge after the shared phase
    runs = tmp_path / "shared" / "runs" / "fql_cfp" / TASK
    two, four = (policy_state(runs / label / "seed3" / "model.zip") for label in ("warmup_steps=2", "warmup_steps=4"))
    assert not same_state(two, four)
    # the evaluation after the shared offline phase ran once, in one of the two runs; the other recorded it
    offline = {label: read_json(runs / label / "seed3" / "evaluations.json")["evaluations"][0] for label in
               ("warmup_steps=2", "warmup_steps=4")}  # fmt: skip
    assert sorted("reused_from" in e for e in offline.values()) == [False, True]
    assert len({json.dumps(e["returns"]) for e in offline.values()}) == 1
    shared_file = pretrained[0] / "offline_evaluation_e2_s103000.json"
    assert read_json(shared_file)["evaluation"]["returns"] == offline["warmup_steps=2"]["returns"]
    own_runs = tmp_path / "own" / "runs" / "fql_cfp" / TASK
    assert not any("reused_from" in read_json(own_runs / label / "seed3" / "evaluations.json")["evaluations"][0]
                   for label in ("warmup_steps=2", "warmup_steps=4"))  # fmt: skip


def test_a_shared_offline_evaluation_of_another_model_is_not_reused(ogbench_data_dir: Path, tmp_path: Path) -> None:
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql_cfp"], seeds=[3], algorithm_overrides={})
    spec["overrides"]["warmup_steps"] = [2, 4]
    grid = load_grid(spec)
    run_grid(grid, tmp_path / "res", backend="serial", printer=None)
    [pretrained] = (tmp_path / "res" / "pretrained").iterdir()
    shared_file = pretrained / "offline_evaluation_e2_s103000.json"
    shared = read_json(shared_file)
    reused = next(f for f in run_folders(tmp_path / "res")
                  if "reused_from" in read_json(f / "evaluations.json")["evaluations"][0])  # fmt: skip
    # as if model.zip had been made again since: the stored result is of another model
    shared["model_sha256"] = "0" * 64
    shared["evaluation"]["returns"] = [123.0, 456.0]
    shared_file.write_text(json.dumps(shared))
    for path in reused.iterdir():
        path.unlink()
    reused.rmdir()
    summary = run_grid(grid, tmp_path / "res", backend="serial", printer=None)
    assert summary.done == 1
    first = read_json(reused / "evaluations.json")["evaluations"][0]
    assert "reused_from" not in first and first["returns"] != [123.0, 456.0] and first["eval_wall_s"] > 0
    assert read_json(shared_file)["model_sha256"] != "0" * 64  # rewritten for the model there now


class SimulatedCrashError(RuntimeError):
    pass


def crash_after_checkpoint(monkeypatch, phase: str) -> None:
    """Make the first checkpoint of ``phase`` (by folder name) raise right after it is saved."""
    from sb3_cfp.common import checkpoint_folder as checkpoints

    real = checkpoints.save_checkpoint
    fired: list[Path] = []

    def save_then_crash(*args: Any, **kwargs: Any) -> Path:
        path = real(*args, **kwargs)
        if f"-{phase}-" in path.name and not fired:
            fired.append(path)
            raise SimulatedCrashError(f"simulated crash after {path.name}")
        return path

    monkeypatch.setattr(checkpoints, "save_checkpoint", save_then_crash)


def resume_grid(data_dir: Path) -> dict[str, Any]:
    return tiny_grid(data_dir, algorithms=["fql_cfp"], seeds=[0], checkpoint_every=2)


@pytest.fixture(scope="module")
def uninterrupted(ogbench_data_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run folder of the resume grid, run without interruption."""
    root = tmp_path_factory.mktemp("uninterrupted")
    assert run_grid(load_grid(resume_grid(ogbench_data_dir)), root, backend="serial", printer=None).done == 1
    return run_folders(root)[0]


@pytest.mark.parametrize("phase", ["warmup", "online"])
def test_interrupted_run_continues_from_its_checkpoint(
    ogbench_data_dir: Path, tmp_path: Path, monkeypatch, phase: str, uninterrupted: Path
) -> None:
    grid = load_grid(resume_grid(ogbench_data_dir))
    with monkeypatch.context() as patch:
        crash_after_checkpoint(patch, phase)
        first = run_grid(grid, tmp_path / "res", backend="serial", printer=None)
    folder = run_folders(tmp_path / "res")[0]
    assert first.done == 0 and "simulated crash" in first.failed[grid.runs[0].run_id]
    status = read_json(folder / "status.json")
    assert status["status"] == "failed" and "SimulatedCrashError: simulated crash" in status["attempts"][0]["traceback"]
    saved = sorted(p.name for p in (folder / "checkpoints").iterdir())
    assert len(saved) == 1 and f"-{phase}-" in saved[0]

    second = run_grid(grid, tmp_path / "res", backend="serial", printer=None)
    assert second.done == 1 and not second.failed
    status = read_json(folder / "status.json")
    assert [a["status"] for a in status["attempts"]] == ["failed", "done"]
    assert status["attempts"][1]["resumed_from"] == saved[0]
    record = check_record(folder, "cfp")
    assert record["resumed_from"] == saved
    assert (folder / "progress.attempt2.csv").is_file()
    first_record = read_json(folder / "evaluations.attempt1.json")  # the failed attempt's record, kept
    assert first_record["status"] == "running" and first_record["evaluations"][0]["phase"] == "offline"
    ref_folder = uninterrupted
    ref_state, state = policy_state(ref_folder / "model.zip"), policy_state(folder / "model.zip")
    ref_record = read_json(ref_folder / "evaluations.json")
    if phase == "warmup":
        # nothing of the env had run yet: the resumed run is the uninterrupted one, bit for bit
        assert same_state(ref_state, state)
        assert [e["returns"] for e in record["evaluations"]] == [e["returns"] for e in ref_record["evaluations"]]
    else:
        # evaluations before the checkpoint are kept; the env restarts, so the rest may differ
        key = lambda e: (e["phase"], e["online_steps"], e["returns"])  # noqa: E731
        kept = [key(e) for e in ref_record["evaluations"] if e["online_steps"] <= int(saved[0].split("-")[-1])]
        assert len(kept) == 2 and [key(e) for e in record["evaluations"][: len(kept)]] == kept


def test_sigkill_mid_grid_then_rerun_finishes_only_the_missing_runs(ogbench_data_dir: Path, tmp_path: Path) -> None:
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql_cfp"], seeds=4)
    grid_file = write_grid(tmp_path / "g.yml", spec)
    results = tmp_path / "res"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    process = subprocess.Popen(
        [sys.executable, "-m", "sb3_cfp.experiments", "run", str(grid_file), "--out", str(results), "--workers", "1"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the kill takes the driver and its worker
    )
    deadline = time.time() + 600  # generous: a loaded machine runs the first job slowly
    done: list[Path] = []
    try:
        while time.time() < deadline and process.poll() is None:
            done = [f for f in run_folders(results) if status_of(f) == "done"]
            if done:
                break
            time.sleep(0.2)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    assert process.returncode == -signal.SIGKILL
    assert 1 <= len(done) < 4, "the grid must be killed after its first run and before its last"
    finished = {f: records_of(f) for f in run_folders(results) if status_of(f) == "done"}
    summary = run_grid(load_grid(grid_file), results, backend="serial", printer=None)
    assert summary.skipped == len(finished) and summary.done == 4 - len(finished) and not summary.failed
    assert all(records_of(f) == before for f, before in finished.items())  # finished runs untouched
    for folder in run_folders(results):
        check_record(folder, "cfp")
    statuses = [read_json(f / "status.json") for f in run_folders(results)]
    interrupted = [s for s in statuses if s["attempts"][0]["status"] == "interrupted"]
    assert all(s["attempts"][-1]["status"] == "done" for s in interrupted)
    assert json.loads((results / "grid.json").read_text())["name"] == "tiny"


def _running_worker_pid(results: Path) -> int | None:
    for record in list(results.glob("pretrained/*/pretrain.json")) + list(results.glob("runs/**/status.json")):
        with contextlib.suppress(ValueError, OSError):
            data = read_json(record)
            if data.get("status") == "running":
                return int(data["attempts"][-1]["pid"])
    return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with contextlib.suppress(OSError):  # a zombie (exited, not yet reaped) counts as gone
        if Path(f"/proc/{pid}/stat").read_text().split(") ")[-1].startswith("Z"):
            return False
    return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_driver_takes_its_workers_with_it(signum: int, ogbench_data_dir: Path, tmp_path: Path) -> None:
    # a job long enough to be running when the driver is killed; only the driver gets the signal
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql_cfp"], seeds=1)
    spec["overrides"]["offline_steps"] = 10**7
    grid_file = write_grid(tmp_path / "g.yml", spec)
    results = tmp_path / "res"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, "-m", "sb3_cfp.experiments", "run", str(grid_file), "--out", str(results)]
    process = subprocess.Popen(
        [*command, "--workers", "1"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    worker = None
    try:
        deadline = time.time() + 300
        while worker is None and time.time() < deadline and process.poll() is None:
            time.sleep(0.2)
            worker = _running_worker_pid(results)
        assert worker is not None and worker != process.pid, "no job started in a worker"
        process.send_signal(signum)
        process.wait(timeout=60)
        deadline = time.time() + 30
        while _alive(worker) and time.time() < deadline:
            time.sleep(0.2)
        assert not _alive(worker), "the worker kept running after its driver died"
    finally:
        if process.poll() is None:
            process.kill()
        if worker is not None and _alive(worker):
            os.kill(worker, signal.SIGKILL)
    assert process.returncode == (-signal.SIGKILL if signum == signal.SIGKILL else 128 + signal.SIGTERM)


def test_a_grid_starts_from_the_pretrained_models_of_another(ogbench_data_dir: Path, tmp_path: Path, capsys) -> None:
    """run --pretrained-from: a second grid with other online settings copies the first one's offline phases."""
    from sb3_cfp.experiments.__main__ import main

    first = tiny_grid(ogbench_data_dir, algorithms=["fql_cfp"], seeds=[3], algorithm_overrides={})
    first["overrides"]["warmup_steps"] = 2
    run_grid(load_grid(first), tmp_path / "first", backend="serial", printer=None)
    [source] = (tmp_path / "first" / "pretrained").iterdir()
    second = {**first, "name": "second", "overrides": {**first["overrides"], "warmup_steps": [0, 4]}}
    grid_file = write_grid(tmp_path / "second.yml", second)
    out = tmp_path / "second"
    args = ["run", str(grid_file), "--out", str(out), "--backend", "serial"]
    assert main([*args, "--pretrained-from", str(tmp_path / "first")]) == 0
    printed = capsys.readouterr().out
    assert "1 pretrained models copied" in printed and "(0 offline phases run)" in printed
    copied = out / "pretrained" / source.name
    assert (copied / "model.zip").read_bytes() == (source / "model.zip").read_bytes()
    for label in ("warmup_steps=0", "warmup_steps=4"):
        record = read_json(out / "runs" / "fql_cfp" / TASK / label / "seed3" / "evaluations.json")
        assert record["compute"]["offline"]["computed_in"] == f"pretrained/{source.name}"
    # the offline evaluation equals the first grid's: the same model and start states
    a = read_json(run_folders(tmp_path / "first")[0] / "evaluations.json")["evaluations"][0]
    b = read_json(out / "runs" / "fql_cfp" / TASK / "warmup_steps=0" / "seed3" / "evaluations.json")["evaluations"][0]
    assert a["returns"] == b["returns"]
    # the copy names its source grid, the runs carry it, and the report counts that offline time apart
    assert read_json(copied / "imported.json") == {"from_grid": first["name"]}
    assert record["compute"]["offline"]["from_grid"] == first["name"]
    report = write_report(out, tmp_path / "report", reps=50)
    updates = read_json(source / "pretrain.json")["compute"]["offline"]["updates"]
    assert len(report["compute"]["methods"]) == 2  # the two warm-up settings, one shared offline phase
    for compute in [*report["compute"]["methods"].values(), report["compute"]["paradigms"]["cfp"]]:
        assert compute["offline_phases"] == 0 and compute["offline_wall_s"] == 0.0
        assert compute["imported_offline_phases"] == 1 and compute["imported_from"] == [first["name"]]
        assert compute["imported_offline_updates"] == updates
    assert f"1 offline phase(s) from `{first['name']}`" in (tmp_path / "report" / "report.md").read_text()
    first_report = write_report(tmp_path / "first", tmp_path / "first_report", reps=50)
    [compute] = first_report["compute"]["methods"].values()
    assert compute["offline_phases"] == 1 and compute["imported_offline_phases"] == 0
    # errors: not a results directory; no shared key (other offline settings)
    assert main([*args, "--pretrained-from", str(tmp_path / "nowhere")]) != 0
    assert "not a results directory" in capsys.readouterr().err
    other = {**second, "name": "other", "overrides": {**second["overrides"], "offline_steps": 5}}
    other_file = write_grid(tmp_path / "other.yml", other)
    assert main(["run", str(other_file), "--out", str(tmp_path / "o"), "--backend", "serial",
                 "--pretrained-from", str(tmp_path / "first")]) != 0  # fmt: skip
    assert "holds no finished pretrained model" in capsys.readouterr().err
    assert not (tmp_path / "o" / "runs").exists()  # nothing ran


def test_a_grid_naming_an_online_setting_imports_the_phase_of_one_that_did_not(
    ogbench_data_dir: Path, tmp_path: Path
) -> None:
    """A Q-loss ablation (``warmup_q_loss: false`` named) from a probe that left it at its default: the keys differ
    only in the names of online-only settings, so --pretrained-from copies the phase under the ablation's key, and
    its runs equal those of the ablation run alone; the reverse (the source named a setting this grid leaves at its
    default, which a shared checkpoint would carry over) is refused."""
    from sb3_cfp.experiments.store import ResultsDirError

    first = tiny_grid(ogbench_data_dir, algorithms=["fql_cfp"], seeds=[3], algorithm_overrides={})
    first["overrides"]["warmup_steps"] = 2
    run_grid(load_grid(first), tmp_path / "first", backend="serial", printer=None)
    [source] = (tmp_path / "first" / "pretrained").iterdir()
    ablation = {**first, "name": "ablation", "overrides": {**first["overrides"], "warmup_q_loss": False}}
    [key] = load_grid(ablation).pretrain_groups()
    assert key != source.name
    run_grid(load_grid(ablation), tmp_path / "abl", backend="serial", printer=None, pretrained_from=tmp_path / "first")
    run_grid(load_grid(ablation), tmp_path / "alone", backend="serial", printer=None)
    copied = tmp_path / "abl" / "pretrained" / key
    assert (copied / "model.zip").read_bytes() == (source / "model.zip").read_bytes()
    assert read_json(copied / "imported.json") == {"from_grid": first["name"], "from_key": source.name}
    assert read_json(copied / "pretrain.source.json") == read_json(source / "pretrain.json")
    assert (
        read_json(copied / "pretrain.json")["pretrain_config"]
        == read_json(tmp_path / "alone" / "pretrained" / key / "pretrain.json")["pretrain_config"]
    )
    a, b = (read_json(run_folders(tmp_path / d)[0] / "evaluations.json") for d in ("abl", "alone"))
    assert a["compute"]["offline"]["computed_in"] == f"pretrained/{key}"
    assert [e["returns"] for e in a["evaluations"]] == [e["returns"] for e in b["evaluations"]]
    with pytest.raises(ResultsDirError, match="holds no finished pretrained model"):
        run_grid(load_grid(first), tmp_path / "back", backend="serial", printer=None, pretrained_from=tmp_path / "abl")


def test_a_longer_offline_phase_continues_a_shorter_one(ogbench_data_dir: Path, tmp_path: Path) -> None:
    """The equal-updates control from a study's pretrained models: a grid whose offline phase is longer copies the
    shorter finished phase of the same settings (--pretrained-from) and continues it, bit for bit the phase it runs
    alone; its offline curve keeps the shorter phase's points and its compute counts both parts."""
    first = tiny_grid(ogbench_data_dir, algorithms=["fql"], seeds=[3], algorithm_overrides={})
    first["overrides"] = {**first["overrides"], "n_timesteps": 1, "env_kwargs": {"max_episode_steps": 10}}
    first["evaluation"] = {"episodes": 1, "every": 1, "offline_every": 3}
    run_grid(load_grid(first), tmp_path / "first", backend="serial", printer=None)
    [source] = (tmp_path / "first" / "pretrained").iterdir()
    control = {**first, "name": "control", "overrides": {**first["overrides"], "offline_steps": 9}}
    run_grid(
        load_grid(control), tmp_path / "control", backend="serial", printer=None, pretrained_from=tmp_path / "first"
    )
    run_grid(load_grid(control), tmp_path / "alone", backend="serial", printer=None)
    [continued] = [p for p in (tmp_path / "control" / "pretrained").iterdir() if p.name != source.name]
    [own] = (tmp_path / "alone" / "pretrained").iterdir()
    assert continued.name == own.name
    info = read_json(continued / "pretrain.json")
    assert info["continued_from"]["pretrain_key"] == source.name and info["continued_from"]["offline_updates"] == 6
    assert "continued_from" not in read_json(own / "pretrain.json")
    assert same_state(policy_state(continued / "model.zip"), policy_state(own / "model.zip"))
    points = [read_json(folder / "offline_curve.json")["points"] for folder in (continued, own)]
    assert [p["offline_updates"] for p in points[0]] == [3, 6, 9]
    assert [p["returns"] for p in points[0]] == [p["returns"] for p in points[1]]
    compute = read_json(continued / "compute.json")["offline"]
    assert compute["updates"] == 9 and compute["wall_s"] > info["continued_from"]["offline_wall_s"] > 0
    # the control's runs start from the continued phase
    [record] = [read_json(f / "evaluations.json") for f in run_folders(tmp_path / "control")]
    assert record["evaluations"][0]["offline_updates"] == 9
    # the report counts the 3 updates run here; the 6 of the first grid are listed apart, not counted twice
    [compute] = write_report(tmp_path / "control", tmp_path / "report", reps=50)["compute"]["methods"].values()
    assert (compute["offline_phases"], compute["offline_updates"], compute["imported_offline_updates"]) == (1, 3, 6)
    assert compute["continued_offline_phases"] == 1 and compute["imported_from"] == [first["name"]]
    assert "and the earlier part of 1 continued here" in (tmp_path / "report" / "report.md").read_text()


def test_a_running_offline_phase_names_its_data(ogbench_data_dir: Path, tmp_path: Path, monkeypatch) -> None:
    """While a shared offline phase runs, its ``pretrain.json`` already records its data files: the plateau report
    reads its curve so far beside finished ones of the same data without calling them a second data version."""
    from sb3_cfp.experiments import jobs

    spec = tiny_grid(ogbench_data_dir, algorithms=["fql"], seeds=[1], algorithm_overrides={})
    spec["evaluation"] = {**spec["evaluation"], "offline_every": 2}
    seen: list[dict] = []
    save = jobs._save_model

    def save_and_look(model, path):  # the offline phase is over, the phase is not yet recorded as done
        if (Path(path).parent / "pretrain.json").is_file():
            seen.append(read_json(Path(path).parent / "pretrain.json"))
        save(model, path)

    monkeypatch.setattr(jobs, "_save_model", save_and_look)
    run_grid(load_grid(spec), tmp_path / "res", backend="serial", printer=None)
    [running] = seen
    assert running["status"] == "running"
    [finished] = [read_json(f / "pretrain.json") for f in (tmp_path / "res" / "pretrained").iterdir()]
    assert running["data"] == finished["data"] and finished["data"][0]["sha256"]


@pytest.mark.parametrize("reuse", [True, False])
def test_an_offline_curve_evaluates_inside_the_offline_phase_without_changing_it(
    reuse: bool, ogbench_data_dir: Path, tmp_path: Path
) -> None:
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql"], seeds=[1], reuse_pretrained=reuse, algorithm_overrides={})
    spec["overrides"]["offline_steps"] = 7  # points at 3 and 6 updates and at the end of the phase (7)
    plain = run_grid(load_grid(spec), tmp_path / "plain", backend="serial", printer=None)
    curved_spec = {**spec, "evaluation": {**spec["evaluation"], "offline_every": 3}}
    curved = run_grid(load_grid(curved_spec), tmp_path / "curve", backend="serial", printer=None)
    assert plain.done == curved.done == 1
    [a], [b] = run_folders(tmp_path / "plain"), run_folders(tmp_path / "curve")
    # evaluating inside the phase (isolated random streams) changes neither training nor the later evaluations
    assert same_state(policy_state(a / "model.zip"), policy_state(b / "model.zip"))
    ra, rb = read_json(a / "evaluations.json"), read_json(b / "evaluations.json")
    assert [e["returns"] for e in ra["evaluations"]] == [e["returns"] for e in rb["evaluations"]]
    folder = next((tmp_path / "curve" / "pretrained").iterdir()) if reuse else b
    curve = read_json(folder / "offline_curve.json")
    assert [p["offline_updates"] for p in curve["points"]] == [3, 6, 7]
    assert curve["every"] == 3 and curve["episodes"] == 2
    # the curve's last point is the evaluation after the offline phase: the run reuses it instead of rerunning it
    last, offline = curve["points"][-1], rb["evaluations"][0]
    assert offline["phase"] == "offline" and offline["returns"] == last["returns"]
    assert offline["reused_from"] == (f"pretrained/{folder.name}" if reuse else "offline_curve")
    # the three points are counted where they ran (the shared phase's compute, or the run's own)
    counted = read_json(folder / "pretrain.json")["compute"] if reuse else rb["compute"]
    assert counted["evaluation"]["count"] == (3 if reuse else 3 + 2)
    assert rb["compute"]["evaluation"]["count"] == ra["compute"]["evaluation"]["count"] + (-1 if reuse else 2)
    # the plateau report reads the curve wherever it lies
    analysis = write_plateau_report(tmp_path / "curve", tmp_path / "plateau")
    assert list(analysis) == [f"{TASK}/fql"] and analysis[f"{TASK}/fql"]["points"] == [3, 6, 7]
    assert "too few seeds (1 < 3)" in (tmp_path / "plateau" / "plateau.md").read_text()
    with Image.open(tmp_path / "plateau" / "offline_curves.png") as image:
        assert round(image.info["dpi"][0]) >= 150


def test_the_next_driver_removes_the_checkpoints_a_killed_one_left_in_a_finished_run(
    ogbench_data_dir: Path, tmp_path: Path
) -> None:
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql"], seeds=[0])
    del spec["algorithm_overrides"]
    results = tmp_path / "res"
    assert run_grid(load_grid(spec), results, backend="serial", printer=None).done == 1
    (folder,) = run_folders(results)
    assert not (folder / "checkpoints").exists()
    left = folder / "checkpoints" / "2-online-000000000020"  # as if killed between the run's end and its clean-up
    left.mkdir(parents=True)
    (left / "model.zip").write_bytes(b"x")
    before = records_of(folder)
    summary = run_grid(load_grid(spec), results, backend="serial", printer=None)
    assert summary.skipped == 1 and summary.done == 0
    assert not (folder / "checkpoints").exists() and records_of(folder) == before
