"""The README's main job, at a tiny budget: both arms through all phases, every evaluation point, the curve, the
summary, and an offline phase that changed the actor."""

from __future__ import annotations

import json

import pytest
import torch as th
from helpers import assert_readable, record_saved_figures

import sb3_cfp
from sb3_cfp.quickstart import build_model, describe_data, main


def test_quickstart_tiny(ogbench_data_dir, tmp_path, monkeypatch) -> None:
    out = tmp_path / "qs"
    figures = record_saved_figures(monkeypatch)
    summary = main(
        [
            "--source", "ogbench", "--env", "cube-double-play-singletask-task2-v0", "--data-dir", str(ogbench_data_dir),
            "--offline-steps", "6", "--warmup-steps", "2", "--online-steps", "4", "--eval-every", "2",
            "--eval-episodes", "2", "--net-arch", "16", "--batch-size", "8", "--alpha", "10",
            "--env-kwargs", '{"max_episode_steps": 5}', "--out", str(out),
        ]
    )  # fmt: skip
    labels = {
        "fql": ["after_offline", "online", "online"],
        "fql_cfp": ["after_offline", "after_warmup", "online", "online"],
    }
    for algo, expected in labels.items():
        records = json.loads((out / algo / "evaluations.json").read_text())
        assert [r["label"] for r in records] == expected
        assert [r["num_timesteps"] for r in records][-2:] == [2, 4]
        assert all(len(r["successes"]) == 2 and len(r["lengths"]) == 2 for r in records)
        timings = json.loads((out / algo / "timings.json").read_text())
        assert timings["total_s"] > 0 and "start->offline" in timings["seconds"]
        row = summary[algo]
        assert row["after_pretraining"]["episodes"] == 2 and row["final"]["online_steps"] == 4
        assert isinstance(row["improved_beyond_ci"], bool)
    assert json.loads((out / "summary.json").read_text())["arms"].keys() == {"fql", "fql_cfp"}
    assert (out / "learning_curve.png").stat().st_size > 5000
    assert_readable(figures, 1)
    assert figures[0]["titles"] == ["fql vs fql_cfp on cube-double-play-singletask-task2-v0\nfrom OGBench play data"]
    # the offline phase changed the actor: the saved one differs from the same seeded initialisation
    settings = json.loads((out / "summary.json").read_text())["settings"]
    initial = build_model("fql_cfp", settings)
    trained = sb3_cfp.load(out / "fql_cfp" / "model.zip")
    assert trained.offline_updates == 6 and trained.warmup_updates == 2 and trained.phase == "online"
    for a, b in zip(initial.policy.actor_bc_flow.parameters(), trained.policy.actor_bc_flow.parameters()):
        assert a.shape == b.shape and not th.equal(a, b)


def test_quickstart_makes_task_demos_once(tmp_path, capsys) -> None:
    argv = [
        "--preset", "cube", "--episodes", "1", "--offline-steps", "4", "--warmup-steps", "2", "--online-steps", "2",
        "--eval-every", "2", "--eval-episodes", "1", "--net-arch", "16", "--batch-size", "8",
        "--env-kwargs", '{"max_episode_steps": 5}', "--arms", "fql_cfp", "--data-dir", str(tmp_path / "data"),
        "--out", str(tmp_path / "qs"),
    ]  # fmt: skip
    summary = main(argv)
    folder = tmp_path / "data" / "cube-double-play-singletask-task1-v0-demos1-noise0.1-seed0"
    meta = json.loads((folder / "demos.json").read_text())
    assert meta["train_episodes"] == 1 and meta["noise"] == 0.1
    assert "generating 1 task-directed demos" in capsys.readouterr().out
    assert summary["fql_cfp"]["final"]["online_steps"] == 2
    settings = json.loads((tmp_path / "qs" / "summary.json").read_text())["settings"]
    assert settings["dataset_kwargs"] == {"dataset_dir": str(folder)} and settings["alpha"] == 300.0
    main(argv)  # the second run reuses the data
    assert "using the demonstrations in" in capsys.readouterr().out


def test_titles_name_the_data() -> None:
    assert describe_data("ogbench-demos", 100, 0.1) == "100 task-directed demos (scripted oracle, noise 0.1; synthetic)"
    assert "not MH" in describe_data("robomimic-scripted", 50, 0.1)
    with pytest.raises(ValueError, match="unknown data source 'minari'"):
        describe_data("minari", 1, 0.0)
