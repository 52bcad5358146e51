"""The report's numbers against a direct computation from the per-run files (synthetic results, no training)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import STEPS, TASKS, assert_readable, fake_results, record_saved_figures
from scipy import stats

from sb3_cfp.experiments.grid import load_grid
from sb3_cfp.experiments.report import curve_points, data_label, load_results, read_run, write_report
from sb3_cfp.experiments.store import claim


def _runs(truth: dict, algo: str, task: str) -> list[dict]:
    return sorted((r for r in truth.values() if r["algo"] == algo and r["env_id"] == task), key=lambda r: r["seed"])


def test_report_numbers_match_a_direct_computation(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    figures = record_saved_figures(monkeypatch)
    truth = fake_results(tmp_path / "res", [0, 1], np.random.default_rng(0))
    report = write_report(tmp_path / "res", tmp_path / "rep", reps=500)
    assert report["methods"] == ["fql", "fql_cfp"] and report["tasks"] == TASKS
    for task in TASKS:
        for algo in ("fql", "fql_cfp"):
            runs = _runs(truth, algo, task)
            offline = [r["evaluations"][0]["success_rate"] for r in runs]
            online = [r["evaluations"][-1]["success_rate"] for r in runs]
            entry = report["per_task"][task][algo]
            assert entry["offline"]["mean"] == pytest.approx(np.mean(offline))
            assert entry["online"]["mean"] == pytest.approx(np.mean(online))
            returns = [r["evaluations"][-1]["return_mean"] for r in runs]
            assert entry["online_return"]["mean"] == pytest.approx(np.mean(returns))
            assert entry["online_return"]["ci"] == pytest.approx([min(returns), max(returns)])
            # two seeds: the bootstrap means are a, (a+b)/2 or b, so the 95% percentile CI is [min, max]
            assert entry["online"]["ci"] == pytest.approx([min(online), max(online)])
            assert entry["offline"]["ci"] == pytest.approx([min(offline), max(offline)])
            curve = report["curves"][task][algo]
            assert curve["steps"] == STEPS
            points = np.array([[v for _, v in curve_points(r["evaluations"])] for r in runs])
            assert curve["mean"] == pytest.approx(points.mean(axis=0).tolist())
            if algo == "fql_cfp":  # the curve starts after the warm-up, not after the offline phase
                assert points[:, 0].tolist() == [r["evaluations"][1]["success_rate"] for r in runs]
            start = points[:, 0]
            assert entry["start"]["mean"] == pytest.approx(start.mean())
            assert entry["gain"]["mean"] == pytest.approx(np.mean(np.subtract(online, offline)))
            assert entry["gain_start"]["mean"] == pytest.approx(np.mean(np.subtract(online, start)))
            gains = np.subtract(online, offline)  # paired: each seed's own difference, CI [min, max] with 2 seeds
            assert entry["gain"]["ci"] == pytest.approx([gains.min(), gains.max()])
        cfp = [r["evaluations"][-1]["success_rate"] for r in _runs(truth, "fql_cfp", task)]
        o2o = [r["evaluations"][-1]["success_rate"] for r in _runs(truth, "fql", task)]
        difference = report["differences"][task]["fql_cfp"]
        assert difference["vs"] == "fql"
        assert difference["online"]["mean"] == pytest.approx(np.mean(cfp) - np.mean(o2o))
        every = [a - b for a in (cfp[0], cfp[1], np.mean(cfp)) for b in (o2o[0], o2o[1], np.mean(o2o))]
        low, high = difference["online"]["ci"]
        assert min(every) - 1e-9 <= low <= high <= max(every) + 1e-9
    for algo in ("fql", "fql_cfp"):
        scores = np.array([[r["evaluations"][-1]["success_rate"] for r in _runs(truth, algo, t)] for t in TASKS]).T
        agg = report["aggregates"][algo]["online"]
        assert agg["iqm"]["point"] == pytest.approx(stats.trim_mean(scores.ravel(), 0.25))
        assert agg["mean"]["point"] == pytest.approx(scores.mean())
        assert agg["iqm"]["ci"][0] <= agg["iqm"]["point"] <= agg["iqm"]["ci"][1]
    cfp = np.array([[r["evaluations"][-1]["success_rate"] for r in _runs(truth, "fql_cfp", t)] for t in TASKS])
    o2o = np.array([[r["evaluations"][-1]["success_rate"] for r in _runs(truth, "fql", t)] for t in TASKS])
    direct = np.mean([np.mean((x[:, None] > y[None]) + 0.5 * (x[:, None] == y[None])) for x, y in zip(cfp, o2o)])
    assert report["probability_of_improvement"]["fql_cfp > fql"]["point"] == pytest.approx(direct)
    # the markdown and LaTeX tables print these numbers, each in its column
    text = (tmp_path / "rep" / "report.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| FQL-CFP | ") and line.count("[") == 4)
    agg = report["aggregates"]["fql_cfp"]
    expected = [agg[field][metric] for metric in ("iqm", "mean") for field in ("offline", "online")]
    assert [cell.split(" [")[0] for cell in row.strip("| ").split(" | ")[1:]] == [
        f"{100 * v['point']:.1f}" for v in expected
    ]
    entry = report["per_task"][TASKS[0]]["fql_cfp"]
    cell = f"{100 * entry['offline']['mean']:.1f} [{100 * entry['offline']['ci'][0]:.1f}, "
    assert cell in text and "FQL-CFP" in text and "FQL-O2O" in text
    phase_section = text.split("## Every phase")[1].split("Mean episode return")[0]
    phase_rows = [line for line in phase_section.splitlines() if line.startswith(f"| {TASKS[0]} | FQL-")]
    assert len(phase_rows) == 2
    o2o_row, cfp_row = (row.strip("| ").split(" | ") for row in phase_rows)
    assert o2o_row[1] == "FQL-O2O" and o2o_row[4] == "–" and o2o_row[7] == "–"
    gain = entry["gain"]
    assert cfp_row[6].startswith(f"{100 * gain['mean']:+.1f} [{100 * gain['ci'][0]:+.1f}, ")
    assert cfp_row[4].startswith(f"{100 * entry['start']['mean']:.1f} [")
    assert "\\rightarrow" in (tmp_path / "rep" / "per_task.tex").read_text()
    for name in ("curves_per_task.png", "curves_aggregate.png", "performance_profile.png"):
        assert (tmp_path / "rep" / name).stat().st_size > 1000
    assert_readable(figures, 3)
    assert json.loads((tmp_path / "rep" / "report.json").read_text())["per_task"] == report["per_task"]


def test_dips_below_the_plateau_against_a_direct_count(tmp_path: Path) -> None:
    """Per run: the first and the worst fine-tuning point against the offline success (CFP's after-warm-up point
    counts, O2O's step 0 is the plateau), Fisher's one-sided p times the number of points; per method the counts."""
    truth = fake_results(tmp_path / "res", [0, 1, 2, 3], np.random.default_rng(7))
    for record in truth.values():  # fake_results writes no episode counts: give every evaluation 10
        for e in record["evaluations"]:
            e["episodes"] = 10
        folder = tmp_path / "res" / "runs" / record["algo"] / record["env_id"] / "default" / f"seed{record['seed']}"
        (folder / "evaluations.json").write_text(json.dumps(record))
    report = write_report(tmp_path / "res", tmp_path / "rep", reps=200)
    for task in TASKS:
        for algo in ("fql", "fql_cfp"):
            runs = _runs(truth, algo, task)
            got = report["dips"][task][algo]
            below = significant = 0
            for run, row in zip(runs, got["per_seed"]):
                evals = run["evaluations"]
                plateau = evals[0]["success_rate"]
                points = [e["success_rate"] for e in evals[1:]]  # CFP: after the warm-up, then online
                worst = min(points)
                p = stats.fisher_exact(
                    [[round(10 * plateau), 10 - round(10 * plateau)], [round(10 * worst), 10 - round(10 * worst)]],
                    alternative="greater",
                ).pvalue
                assert row["plateau"] == plateau and row["first"] == points[0] and row["worst"] == worst
                assert row["p"] == pytest.approx(min(1.0, p * len(points)))
                below += worst < plateau
                significant += min(1.0, p * len(points)) < 0.05
            assert (got["runs"], got["below"], got["significant"]) == (4, below, significant)
            first = [r["first"] - r["plateau"] for r in got["per_seed"]]
            assert got["first_minus_plateau"]["mean"] == pytest.approx(np.mean(first))
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "## Dips below the plateau" in text
    # an offline-only control has no fine-tuning points, so no dips
    fake_results(tmp_path / "ctl", [0, 1], np.random.default_rng(8), steps=[0, 1])
    control = write_report(tmp_path / "ctl", tmp_path / "ctl_rep", reps=50)
    assert control["dips"] == {} and "## Dips" not in (tmp_path / "ctl_rep" / "report.md").read_text()


def test_report_is_reproducible_and_lists_missing_runs(tmp_path: Path) -> None:
    missing = f"fql/{TASKS[1]}/default/seed2"
    fake_results(tmp_path / "res", [0, 1, 2], np.random.default_rng(1), skip=(missing,))
    first = write_report(tmp_path / "res", tmp_path / "a", reps=300, seed=3)
    second = write_report(tmp_path / "res", tmp_path / "b", reps=300, seed=3)
    assert first["per_task"] == second["per_task"] and first["aggregates"] == second["aggregates"]
    assert first["missing_runs"] == {missing: "not started"}
    assert first["aggregate_tasks"] == [TASKS[0], TASKS[2]] and first["aggregate_tasks_dropped"] == [TASKS[1]]
    assert first["per_task"][TASKS[1]]["fql"]["seeds"] == [0, 1]
    assert missing in (tmp_path / "a" / "report.md").read_text()
    assert len(load_results(tmp_path / "res").runs) == 17


def test_report_of_an_empty_or_foreign_directory(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="not a results directory"):
        write_report(tmp_path, tmp_path / "rep")
    claim(tmp_path / "res", load_grid({"algorithms": ["fql"], "envs": [TASKS[0]], "seeds": 1}))
    with pytest.raises(ValueError, match="has no finished run"):
        write_report(tmp_path / "res", tmp_path / "rep")


def test_a_damaged_record_is_listed_not_fatal(tmp_path: Path) -> None:
    fake_results(tmp_path / "res", [0, 1], np.random.default_rng(2))
    damaged = f"fql_cfp/{TASKS[0]}/default/seed1"
    (tmp_path / "res" / "runs" / damaged / "evaluations.json").write_text("{")
    results = load_results(tmp_path / "res")
    assert len(results.runs) == 11 and "unreadable evaluations.json: JSONDecodeError" in results.missing[damaged]


def test_an_offline_only_control_has_no_fine_tuning_columns(tmp_path: Path) -> None:
    fake_results(tmp_path / "control", [0, 1, 2], np.random.default_rng(3), steps=[0, 1])
    write_report(tmp_path / "control", tmp_path / "rc", reps=100)
    lines = [line for line in (tmp_path / "rc" / "report.md").read_text().splitlines() if line.startswith("| cube")]
    phase_rows = [line for line in lines if "| 3 |" in line]  # the phase table: task | method | seeds | ...
    assert len(phase_rows) == 6 and all(line.endswith("| – (no online phase) | – | – |") for line in phase_rows)
    assert not any("*" in line for line in phase_rows)
    task_rows = [line for line in lines if line not in phase_rows and "→" not in line]  # the per-task table
    assert len(task_rows) == 3 and all(line.count("(offline only)") == 2 for line in task_rows)
    fake_results(tmp_path / "study", [0, 1, 2], np.random.default_rng(3))
    write_report(tmp_path / "study", tmp_path / "rs", reps=100)
    study = (tmp_path / "rs" / "report.md").read_text()
    assert "(no online phase)" not in study and "(offline only)" not in study


def test_compare_pairs_the_seeds_two_grids_share(tmp_path: Path) -> None:
    from sb3_cfp.experiments.__main__ import main
    from sb3_cfp.experiments.report import compare_results

    study = fake_results(tmp_path / "study", [0, 1, 2, 3], np.random.default_rng(4))
    control = fake_results(tmp_path / "control", [1, 2, 3, 7], np.random.default_rng(5))
    comparison = compare_results(tmp_path / "study", tmp_path / "control", "online", "offline", reps=500, seed=1)
    assert len(comparison["rows"]) == 6  # 2 methods x 3 tasks
    row = next(r for r in comparison["rows"] if r["method"] == "fql_cfp" and r["task"] == TASKS[2])
    assert row["seeds"] == [1, 2, 3]  # only the shared seeds, paired by seed
    a = [r["evaluations"][-1]["success_rate"] for r in _runs(study, "fql_cfp", TASKS[2]) if r["seed"] in (1, 2, 3)]
    b = [r["evaluations"][0]["success_rate"] for r in _runs(control, "fql_cfp", TASKS[2]) if r["seed"] in (1, 2, 3)]
    assert row["a"] == a and row["b"] == b
    diff = np.subtract(a, b)
    assert row["difference"]["mean"] == pytest.approx(diff.mean())
    low, high = row["difference"]["ci"]
    assert diff.min() - 1e-12 <= low <= diff.mean() <= high <= diff.max() + 1e-12
    assert row["a_higher"] == int((diff > 0).sum())
    with pytest.raises(ValueError, match="unknown field"):
        compare_results(tmp_path / "study", tmp_path / "control", "final")
    other = fake_results(tmp_path / "other", [9], np.random.default_rng(6))
    assert other
    with pytest.raises(ValueError, match="share no finished"):
        compare_results(tmp_path / "study", tmp_path / "other")
    out = tmp_path / "cmp" / "control.md"
    assert (
        main(["compare", str(tmp_path / "study"), str(tmp_path / "control"), "--field-b", "offline", "--out", str(out)])
        == 0
    )
    assert "A − B (paired)" in out.read_text() and json.loads(out.with_suffix(".json").read_text())["rows"]
    # at equal online steps: the point of each run's curve at that step
    step = STEPS[1]
    at = compare_results(tmp_path / "study", tmp_path / "control", f"online@{step}", f"online@{step}", reps=100)
    row = next(r for r in at["rows"] if r["method"] == "fql" and r["task"] == TASKS[0])
    expected = [next(e["success_rate"] for e in r["evaluations"] if e["online_steps"] == step)
                for r in _runs(study, "fql", TASKS[0]) if r["seed"] in row["seeds"]]  # fmt: skip
    assert row["a"] == expected and row["seeds"] == [1, 2, 3]
    with pytest.raises(ValueError, match="no evaluation at online step 7"):
        compare_results(tmp_path / "study", tmp_path / "control", "online@7")
    with pytest.raises(ValueError, match="expected online@<online env steps>"):
        compare_results(tmp_path / "study", tmp_path / "control", "online@ten")


def test_compare_sets_an_ablation_setting_against_the_study_method(tmp_path: Path) -> None:
    from sb3_cfp.experiments.report import compare_results, compare_table

    fake_results(tmp_path / "study", [0, 1, 2], np.random.default_rng(8))
    sweep = {"fql_cfp": {"warmup_steps": [0, 850]}}
    ablation = fake_results(tmp_path / "ablation", [0, 1, 2], np.random.default_rng(9), algorithm_overrides=sweep)
    comparison = compare_results(tmp_path / "ablation", tmp_path / "study", "start", "start", reps=100)
    rows = {(r["method"], r["task"]): r for r in comparison["rows"]}
    assert {m for m, _ in rows} == {"fql", "fql_cfp [warmup_steps=0]", "fql_cfp [warmup_steps=850]"}
    row = rows["fql_cfp [warmup_steps=0]", TASKS[1]]
    assert row["b_method"] == "fql_cfp" and "b_method" not in rows["fql", TASKS[1]]
    mine = [r for r in ablation.values() if r["setting_label"] == "warmup_steps=0" and r["env_id"] == TASKS[1]]
    assert row["a"] == [r["evaluations"][1]["success_rate"] for r in sorted(mine, key=lambda r: r["seed"])]
    assert "| FQL-CFP [warmup_steps=0] vs FQL-CFP |" in compare_table(comparison)
    # the other way round B has two fql_cfp methods: no single counterpart, so only fql pairs
    back = compare_results(tmp_path / "study", tmp_path / "ablation", reps=100)
    assert {r["method"] for r in back["rows"]} == {"fql"}


def test_a_one_seed_report_says_it_has_no_confidence_intervals(tmp_path: Path, capsys) -> None:
    from sb3_cfp.experiments.__main__ import main

    fake_results(tmp_path / "one", [0], np.random.default_rng(7))
    assert main(["report", str(tmp_path / "one"), "--out", str(tmp_path / "rep"), "--n-bootstrap", "50"]) == 0
    warning = capsys.readouterr().err
    assert "warning: Too few seeds for a confidence interval: every cell. A bootstrap over one seed" in warning
    assert "not an uncertainty estimate" in (tmp_path / "rep" / "report.md").read_text()
    assert main(["compare", str(tmp_path / "one"), str(tmp_path / "one"), "--n-bootstrap", "50"]) == 0
    assert "Too few seeds for a confidence interval" in capsys.readouterr().out
    fake_results(tmp_path / "two", [0, 1], np.random.default_rng(7), skip=(f"fql/{TASKS[1]}/default/seed1",))
    note = write_report(tmp_path / "two", tmp_path / "rep2", reps=50)["too_few_seeds"]
    assert note.startswith(f"Too few seeds for a confidence interval: FQL-O2O on {TASKS[1]} (1 seed). A bootstrap")
    fake_results(tmp_path / "three", [0, 1], np.random.default_rng(7))
    assert write_report(tmp_path / "three", tmp_path / "rep3", reps=50)["too_few_seeds"] is None
    assert "Too few seeds" not in (tmp_path / "rep3" / "report.md").read_text()


def test_data_label_names_what_the_data_were() -> None:
    demos = {"train_episodes": 100, "kind": "task-directed demonstrations (synthetic)"}
    assert data_label(["/d/cube-double-play-v0.npz"], "/d", demos) == "100 task-directed demos (synthetic)"
    assert data_label(["/d/x/a.npz", "/d/x/a-val.npz"], None, None) == "data: /d/x"
    assert data_label([], "data/ogbench/play", None) == "data: data/ogbench/play"
    assert data_label([], None, None) == "data: the loader's default files for the id"


def test_run_titles_come_from_the_records_alone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fake_results(tmp_path / "res", [0], np.random.default_rng(0))
    records = sorted((tmp_path / "res").rglob("evaluations.json"))
    record = json.loads(records[0].read_text())
    record["data"] = [{"path": "data/demos/cube-double-play-v0.npz", "bytes": 1, "sha256": "0" * 64}]
    record["demos"] = {"train_episodes": 7}
    records[0].write_text(json.dumps(record))
    config = {"config": {"kwargs": {"dataset_kwargs": {"dataset_dir": "data/play"}}}}
    (records[1].parent / "config.json").write_text(json.dumps(config))
    # a demos.json on this machine where the second run's data were does not change its title
    monkeypatch.chdir(tmp_path)
    (tmp_path / "data" / "play").mkdir(parents=True)
    (tmp_path / "data" / "play" / "demos.json").write_text(json.dumps({"train_episodes": 9}))
    assert read_run(records[0]).data_label == "7 task-directed demos (synthetic)"
    assert read_run(records[1]).data_label == "data: data/play"


def test_committed_records_are_titled_with_their_data_folder() -> None:
    committed = Path(__file__).resolve().parents[1] / "docs" / "results" / "cube" / "records" / "cpu_study_cube"
    labels = {run.data_label for run in load_results(committed).runs}
    assert labels == {"data: data/ogbench_demos/cube-double-task1"}
