"""The overview over several studies: the numbers of the reports and comparisons it names, one row per method."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import assert_readable, record_saved_figures

from sb3_cfp.experiments.__main__ import main
from sb3_cfp.experiments.overview import overview_table, read_spec, write_overview

TASK = "cube-double-play-singletask-task1-v0"


def _stat(mean: float, low: float, high: float) -> dict:
    return {"mean": mean, "ci": [low, high]}


def _study(root: Path) -> Path:
    report = {
        "per_task": {
            TASK: {
                "fql": {"seeds": [0, 1, 2], "offline": _stat(0.1, 0.0, 0.2), "start": _stat(0.1, 0.0, 0.2),
                        "online": _stat(0.5, 0.4, 0.6)},
                "fql_cfp": {"seeds": [0, 1, 2], "offline": _stat(0.2, 0.1, 0.3), "start": _stat(0.3, 0.2, 0.4),
                            "online": _stat(0.7, 0.6, 0.8)},
            }
        },
        "differences": {TASK: {"fql_cfp": {"vs": "fql", "online": _stat(0.2, 0.05, 0.35)}}},
    }  # fmt: skip
    (root / "study").mkdir()
    (root / "study" / "report.json").write_text(json.dumps(report))
    compare = {"rows": [{"task": TASK, "method": "fql", "b_mean": _stat(0.45, 0.3, 0.6),
                         "difference": _stat(0.05, -0.1, 0.2)}]}  # fmt: skip
    (root / "compare.json").write_text(json.dumps(compare))
    spec = root / "spec.yml"
    spec.write_text("title: T\nstudies:\n  - {label: S, report: study, control: compare.json}\n")
    return spec


def test_rows_carry_each_reports_numbers(tmp_path: Path) -> None:
    table = overview_table(read_spec(_study(tmp_path))[1])
    fql, cfp = table.to_dict(orient="records")
    assert fql["method"] == "fql" and fql["seeds"] == 3
    assert fql["after offline"] == {"mean": 10.0, "low": 0.0, "high": 20.0}
    assert fql["after warm-up"] is None and fql["CFP − O2O"] is None  # O2O has neither
    assert fql["control"]["mean"] == 45.0 and fql["fine-tuned − control"]["mean"] == pytest.approx(5.0)
    assert cfp["after warm-up"]["mean"] == 30.0 and cfp["fine-tuned"]["mean"] == 70.0
    assert cfp["control"] is None and cfp["CFP − O2O"]["low"] == pytest.approx(5.0)  # no control row for CFP


def test_markdown_marks_intervals_that_exclude_zero(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    figures = record_saved_figures(monkeypatch)
    assert main(["overview", str(_study(tmp_path)), "--out", str(tmp_path / "out")]) == 0
    text = (tmp_path / "out" / "overview.md").read_text()
    fql, cfp = (line for line in text.splitlines() if line.startswith("| S "))
    assert "+5.0 [-10.0, +20.0] " in fql and "*" not in fql and "| –" in fql
    assert "+20.0 [+5.0, +35.0]*" in cfp and "30.0 [20.0, 40.0]" in cfp
    assert len(json.loads((tmp_path / "out" / "overview.json").read_text())) == 2
    assert_readable(figures, 1)
    assert figures[0]["titles"] == ["T"]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("title: T\n", "non-empty 'studies' list"),
        ("studies:\n  - {report: study}\n", "study 0 lacks ['label']"),
        ("studies:\n  - {label: S, report: nowhere}\n", "nowhere/report.json does not exist"),
    ],
)
def test_bad_specs_are_named(tmp_path: Path, spec: str, message: str) -> None:
    path = tmp_path / "spec.yml"
    path.write_text(spec)
    with pytest.raises((ValueError, FileNotFoundError), match=message.replace("[", r"\[").replace("]", r"\]")):
        write_overview(path, tmp_path / "out")
    assert main(["overview", str(path), "--out", str(tmp_path / "out")]) == 2
