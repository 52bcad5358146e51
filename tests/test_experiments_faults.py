"""Faults around a grid: a full disk while a checkpoint is written, two drivers on one results directory (one of them
killed), and a Ray worker killed in the middle of a run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from test_experiments import REPO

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
