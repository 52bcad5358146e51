"""The README's main job, at a tiny budget: the default (pretrain once, then fine-tuning and its equal-updates
control side by side, the pretrained model kept for the next run) and the two-arm job, every evaluation point, the
curve, the summary, and an offline phase that changed the actor."""

from __future__ import annotations

import json

import pytest
import torch as th
from helpers import assert_readable, record_saved_figures

import sb3_cfp
from sb3_cfp.quickstart import (
    DEFAULT_PRESET,
    PRESETS,
    build_model,
    build_parser,
    curve_records,
    describe_data,
    main,
    pretrained_dir,
    summarise,
)


def test_default_job_is_the_plateau_study_with_its_control() -> None:
    preset = PRESETS[DEFAULT_PRESET]
    assert DEFAULT_PRESET == "plateau" and preset.control and preset.arms == ("fql_cfp",)
    # one seed of experiments/plateau_study_cube_25demos.yml and its control
    budget = (preset.episodes, preset.offline_steps, preset.warmup_steps, preset.online_steps)
    assert budget == (25, 150_000, 2_000, 20_000) and preset.alpha == 300 and preset.net_arch == (128, 128)
    assert preset.env == "cube-double-play-singletask-task1-v0" and preset.env_kwargs == {"max_episode_steps": 200}


def test_quickstart_control_tiny(ogbench_data_dir, tmp_path, monkeypatch, capsys) -> None:
    out = tmp_path / "qs"
    figures = record_saved_figures(monkeypatch)
    argv = [
        "--source", "ogbench", "--env", "cube-double-play-singletask-task2-v0", "--data-dir", str(ogbench_data_dir),
        "--offline-steps", "6", "--warmup-steps", "2", "-n", "4", "--eval-freq", "2", "--eval-episodes", "3",
        "--net-arch", "16", "--batch-size", "8", "--alpha", "10", "--env-kwargs", "max_episode_steps:5",
        "--control", "--no-compile-update", "--algo", "fql", "fql_cfp", "--out", str(out),
    ]  # fmt: skip
    summary = main(argv)
    assert capsys.readouterr().out.count("trained now") == 2
    labels = {
        "fql": ["after_offline", "online", "online"],
        "fql_cfp": ["after_offline", "after_warmup", "online", "online"],
    }
    updates = {"fql": 6 + 4, "fql_cfp": 6 + 2 + 4}  # the control spends fine-tuning's updates offline
    settings = json.loads((out / "summary.json").read_text())["settings"]
    for algo, expected in labels.items():
        records = json.loads((out / algo / "evaluations.json").read_text())
        assert [r["label"] for r in records] == expected and records[0]["offline_updates"] == 6
        assert [r["num_timesteps"] for r in records][-2:] == [2, 4]
        control = json.loads((out / algo / "control.json").read_text())
        assert [(r["label"], r["offline_updates"], r["num_timesteps"]) for r in control] == [
            ("control", updates[algo], 0)
        ]
        assert len(control[0]["successes"]) == 3
        row = summary[algo]
        assert row["control"]["offline_updates"] == updates[algo] and row["control"]["episodes"] == 3
        diff = row["fine_tuned_minus_control"]
        assert diff["successes"] == row["final"]["successes"] - row["control"]["successes"]
        assert 0 <= diff["p_value"] <= 1 and isinstance(diff["beat_control"], bool)
        # the kept model is the end of the offline phase, and that phase changed the actor
        kept = sb3_cfp.load(pretrained_dir(out, algo, settings) / "model.zip")
        assert kept.offline_updates == 6 and kept.num_timesteps == 0
        initial = build_model(algo, settings)
        for a, b in zip(initial.policy.actor_bc_flow.parameters(), kept.policy.actor_bc_flow.parameters()):
            assert a.shape == b.shape and not th.equal(a, b)
    assert (out / "learning_curve.png").stat().st_size > 5000
    assert_readable(figures, 1)
    # a second run with the same settings keeps the pretrained models and gives the same episodes
    kept_files = {algo: pretrained_dir(out, algo, settings) / "model.zip" for algo in labels}
    mtimes = {algo: path.stat().st_mtime_ns for algo, path in kept_files.items()}
    again = main(argv)
    text = capsys.readouterr().out
    assert text.count("kept from an earlier run with these settings") == 2 and "trained now" not in text
    assert "replacing the records of an earlier run" in text
    assert {algo: path.stat().st_mtime_ns for algo, path in kept_files.items()} == mtimes
    for algo in labels:
        assert again[algo]["evaluations"] == summary[algo]["evaluations"]
        assert again[algo]["control"] == summary[algo]["control"]
    # a damaged kept model is named, with what to do, instead of being trained over or loaded half
    kept_files["fql_cfp"].write_bytes(kept_files["fql_cfp"].read_bytes()[:100])
    with pytest.raises(RuntimeError, match="fql_cfp (fine-tuning|control) worker failed.*could not be loaded.*delete"):
        main([*argv[: argv.index("--algo")], "--algo", "fql_cfp", "--out", str(out)])


def test_quickstart_tiny(ogbench_data_dir, tmp_path, monkeypatch) -> None:
    out = tmp_path / "qs"
    figures = record_saved_figures(monkeypatch)
    summary = main(
        [
            "--source", "ogbench", "--env", "cube-double-play-singletask-task2-v0", "--data-dir", str(ogbench_data_dir),
            "--offline-steps", "6", "--warmup-steps", "2", "-n", "4", "--eval-freq", "2",
            "--eval-episodes", "2", "--net-arch", "16", "--batch-size", "8", "--alpha", "10",
            "--env-kwargs", "max_episode_steps:5", "--no-control", "--algo", "fql", "fql_cfp", "--out", str(out),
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
        "--preset", "cube", "--num-episodes", "1", "--offline-steps", "4", "--warmup-steps", "2", "-n", "2",
        "--eval-freq", "2", "--eval-episodes", "1", "--net-arch", "16", "--batch-size", "8",
        "--env-kwargs", "max_episode_steps:5", "--algo", "fql_cfp", "--data-dir", str(tmp_path / "data"),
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


def _evaluation(label: str, steps: int, successes: int, episodes: int = 50) -> dict:
    return {"label": label, "num_timesteps": steps, "successes": [1.0] * successes + [0.0] * (episodes - successes)}


def _write_records(out, algo: str, records: list[dict]) -> None:
    (out / algo).mkdir(parents=True)
    (out / algo / "evaluations.json").write_text(json.dumps(records))


def test_summary_measures_cfp_from_after_its_warmup(tmp_path) -> None:
    # as on the README's run: 10/50 after the warm-up, 19/50 at the end (from 0/50 after offline it would count)
    cfp_records = [_evaluation("after_offline", 0, 0), _evaluation("after_warmup", 0, 10)]
    cfp_records += [_evaluation("online", 5000, 15), _evaluation("online", 10000, 19)]
    _write_records(tmp_path, "fql_cfp", cfp_records)
    _write_records(tmp_path, "qcfql", [_evaluation("after_offline", 0, 5), _evaluation("online", 10000, 17)])
    summary = summarise(tmp_path, ("fql_cfp", "qcfql"))
    cfp = summary["fql_cfp"]
    assert cfp["after_pretraining"]["successes"] == 10 and cfp["after_pretraining"]["label"] == "after_warmup"
    assert cfp["improved_beyond_ci"] is False  # [0.11, 0.33] -> [0.26, 0.52] overlap
    o2o = summary["qcfql"]
    assert o2o["after_pretraining"]["successes"] == 5 and o2o["after_pretraining"]["label"] == "after_offline"
    assert o2o["improved_beyond_ci"] is True


def test_curves_start_at_the_end_of_pretraining() -> None:
    records = [_evaluation("after_offline", 0, 5), _evaluation("after_warmup", 0, 8), _evaluation("online", 10, 9)]
    o2o = [records[0], records[2]]
    for algo in ("fql", "qcfql"):  # every O2O arm keeps its step-0 point
        assert curve_records(algo, o2o) == o2o
    for algo in ("fql_cfp", "qcfql_cfp"):  # CFP's step-0 point is after the warm-up
        assert curve_records(algo, records) == records[1:]


def test_old_option_names_still_work_and_warn() -> None:
    new = build_parser().parse_args(["-n", "4", "--eval-freq", "2", "--num-episodes", "3", "--algo", "fql",
                                     "--workers", "1", "--env-kwargs", "max_episode_steps:5"])  # fmt: skip
    with pytest.warns(FutureWarning) as caught:
        old = build_parser().parse_args(
            ["--online-steps", "4", "--eval-every", "2", "--episodes", "3", "--arms", "fql", "--sequential",
             "--env-kwargs", '{"max_episode_steps": 5}']
        )  # fmt: skip
    assert vars(old) == vars(new)
    messages = sorted(str(w.message) for w in caught)
    assert "--online-steps is deprecated; use --n-timesteps" in messages
    assert "--sequential is deprecated; use --workers 1" in messages
    assert "a JSON object for --env-kwargs is deprecated; use key:value pairs" in messages


def test_help_names_every_preset_default(capsys) -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--help"])
    text = capsys.readouterr().out
    assert "the preset's;" in text and "(default: the preset's)" not in text
    assert "cube: 5000, lift: 10000" in text and "cube: max_episode_steps:200, lift: none" in text
    assert "``" not in text and ":class:" not in text


def test_titles_name_the_data() -> None:
    assert describe_data("ogbench-demos", 100, 0.1) == "100 task-directed demos (scripted oracle, noise 0.1; synthetic)"
    assert "not MH" in describe_data("robomimic-scripted", 50, 0.1)
    with pytest.raises(ValueError, match="unknown data source 'minari'"):
        describe_data("minari", 1, 0.0)
