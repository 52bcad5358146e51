"""Faults around a grid: a full disk while a checkpoint is written, two drivers on one results directory (one of them
killed), and a Ray worker killed in the middle of a run."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from test_experiments import REPO, check_record, records_of, run_folders, status_of, tiny_grid, write_grid

from sb3_cfp.experiments.store import read_json

TESTS = Path(__file__).resolve().parent

FULL_DISK = """
import resource, signal, sys
sys.path.insert(0, {tests!r})
from helpers import PointEnv, make_dataset, make_model
from sb3_cfp.experiments.checkpoints import save_checkpoint

model = make_model("fql_cfp", offline_steps=10)
model.pretrain(steps=2)
first = save_checkpoint(model, {folder!r})
model.save({single!r})
model.pretrain(steps=2)
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit then fails with EFBIG instead of killing us
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))
for save in (lambda: save_checkpoint(model, {folder!r}), lambda: model.save({single!r})):
    try:
        save()
    except OSError as exc:
        print("ERROR", exc, flush=True)
"""


def test_a_full_disk_during_a_checkpoint_leaves_the_previous_one_loadable(tmp_path: Path) -> None:
    import sb3_cfp
    from sb3_cfp.experiments.checkpoints import latest_checkpoint, load_checkpoint, read_meta

    folder, single = tmp_path / "checkpoints", tmp_path / "model.zip"
    code = FULL_DISK.format(tests=str(TESTS), folder=str(folder), single=str(single))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    errors = [line for line in done.stdout.splitlines() if line.startswith("ERROR")]
    assert len(errors) == 2, done.stdout
    assert "checkpoint 0-offline-000000000004 could not be written" in errors[0]
    assert "File too large" in errors[0] and "the previous checkpoint 0-offline-000000000002 is kept" in errors[0]
    assert f"writing {str(single)!r} failed (File too large); the previous file is unchanged" in errors[1]
    newest = latest_checkpoint(folder)
    assert newest is not None and newest.name == "0-offline-000000000002"
    assert sorted(p.name for p in folder.iterdir()) == [newest.name]  # no partial checkpoint left behind
    from helpers import PointEnv, make_dataset

    model = load_checkpoint(newest, "fql_cfp", PointEnv(), dataset=make_dataset(4))
    assert model.offline_updates == 2 and read_meta(newest)["offline_updates"] == 2
    assert sb3_cfp.load(single, env=PointEnv()).offline_updates == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoints", "model.zip"]


def _driver(grid_file: Path, results: Path, *extra: str) -> subprocess.Popen:
    """``experiments run`` in its own process group (a kill of the group takes the driver and its workers)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, "-m", "sb3_cfp.experiments", "run", str(grid_file), "--out", str(results), *extra]
    return subprocess.Popen(
        command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )


def _kill_group(process: subprocess.Popen) -> None:
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
    process.wait()


def _wait_for(condition, process: subprocess.Popen, timeout: float = 600) -> None:
    deadline = time.time() + timeout
    while not condition():
        assert process.poll() is None, f"the driver ended early: {process.communicate()[1][-3000:]}"
        assert time.time() < deadline, "timed out"
        time.sleep(0.1)


def _attempt_pids(results: Path) -> dict[str, list[tuple[int, str]]]:
    """Folder -> (pid, status) of every attempt recorded in its status file."""
    records = list(results.glob("runs/**/status.json")) + list(results.glob("pretrained/*/pretrain.json"))
    return {str(p.parent): [(a["pid"], a["status"]) for a in read_json(p)["attempts"]] for p in records}


def test_a_second_driver_is_refused_and_takes_over_after_a_sigkill(ogbench_data_dir: Path, tmp_path: Path) -> None:
    """One driver per results directory: a second one is refused while the first runs (and writes nothing); after a
    SIGKILL of the first, the next driver finishes the grid, and every run is done exactly once."""
    spec = tiny_grid(ogbench_data_dir, algorithms=["fql_cfp"], seeds=3)
    grid_file = write_grid(tmp_path / "g.yml", spec)
    results = tmp_path / "res"
    first = _driver(grid_file, results, "--workers", "1")
    try:
        _wait_for(
            lambda: (results / "driver.json").is_file() and any(results.glob("pretrained/*/pretrain.json")), first
        )
        second = _driver(grid_file, results, "--workers", "1")
        _, err = second.communicate(timeout=300)
        assert second.returncode == 2, err
        assert f"another driver is running a grid in {str(results.absolute())!r} (pid {first.pid} on " in err
        assert "two drivers on one results directory are refused" in err
        assert first.poll() is None, "the first driver should still be running"
        _wait_for(lambda: any(status_of(f) == "done" for f in run_folders(results)), first)
    finally:
        _kill_group(first)
    before = _attempt_pids(results)
    finished = {str(f): records_of(f) for f in run_folders(results) if status_of(f) == "done"}
    assert 1 <= len(finished) < 3
    assert all(pid != second.pid for attempts in before.values() for pid, _ in attempts)  # the refused one wrote none
    third = _driver(grid_file, results, "--workers", "1")
    out, err = third.communicate(timeout=600)
    assert third.returncode == 0, err
    assert f"{3 - len(finished)} runs done, {len(finished)} finished before, 0 failed" in out
    assert all(records_of(Path(f)) == shot for f, shot in finished.items())  # nothing finished was run again
    for folder in run_folders(results):
        check_record(folder, "cfp")  # complete records: no evaluation lost or repeated
    after = _attempt_pids(results)
    for folder, attempts in after.items():
        assert attempts[-1][1] == "done" and sum(status == "done" for _, status in attempts) == 1, (folder, attempts)
        assert attempts[: len(before.get(folder, []))] == [
            (pid, "interrupted" if status == "running" else status) for pid, status in before.get(folder, [])
        ]


def _kill_after_checkpoint(folder: Path, killed: list[int], stop: threading.Event) -> None:
    """SIGKILL the worker running the job in ``folder`` once it has saved a checkpoint of its online phase."""
    while not stop.is_set():
        online = list((folder / "checkpoints").glob("2-online-*"))
        status = folder / "status.json"
        if online and status.is_file():
            with contextlib.suppress(ValueError, OSError):
                attempt = read_json(status)["attempts"][-1]
                if attempt["status"] == "running":
                    os.kill(attempt["pid"], signal.SIGKILL)
                    killed.append(attempt["pid"])
                    return
        time.sleep(0.01)


def test_a_killed_ray_worker_is_retried_from_its_last_checkpoint(ogbench_data_dir: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray")
    from sb3_cfp.experiments import load_grid, run_grid

    spec = tiny_grid(ogbench_data_dir, algorithms=["fql"], seeds=[0], algorithm_overrides={}, checkpoint_every=100)
    spec["overrides"].update(n_timesteps=400, learning_starts=0)
    spec["evaluation"] = {"episodes": 1, "every": 200}
    grid = load_grid(spec)
    folder = tmp_path / "res" / "runs" / grid.runs[0].run_id
    killed: list[int] = []
    stop = threading.Event()
    killer = threading.Thread(target=_kill_after_checkpoint, args=(folder, killed, stop), daemon=True)
    killer.start()
    try:
        summary = run_grid(grid, tmp_path / "res", backend="ray", workers=1, printer=None)
    finally:
        stop.set()
        killer.join()
    assert killed, "the run ended before it could be killed"
    assert (summary.done, summary.failed) == (1, {})
    status = read_json(folder / "status.json")
    assert [a["status"] for a in status["attempts"]] == ["interrupted", "done"]
    assert status["attempts"][0]["pid"] == killed[0] != status["attempts"][1]["pid"]
    resumed = status["attempts"][1]["resumed_from"]
    assert resumed.startswith("2-online-") and int(resumed.split("-")[-1]) % 100 == 0
    record = read_json(folder / "evaluations.json")
    assert record["resumed_from"] == [resumed] and record["status"] == "done"
    assert [e["online_steps"] for e in record["evaluations"] if e["phase"] == "online"] == [200, 400]
