"""One table and one figure over several studies: per study and method, success after the offline phase, after the
warm-up, after fine-tuning and in the equal-updates control, with fine-tuned − control and CFP − O2O.

It reads what ``experiments report`` and ``experiments compare`` wrote (``report.json``, the comparison's JSON), so
every number is the one in those reports, and the reports in turn recompute from their records. A spec file names
the studies::

    title: Does online fine-tuning beat more offline training?
    studies:
      - label: Cube Double, 5k offline updates
        report: cube                                     # <root>/cube/report.json
        control: cube_control/compare_with_study.json    # A: the study's online score, B: the control's (optional)

    python -m sb3_cfp.experiments overview docs/results/overview.yml --out docs/results/overview
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from sb3_cfp import registry
from sb3_cfp.experiments.report import display_name
from sb3_cfp.experiments.report.tables import estimate, markdown, pct, signed_pct

COLUMNS = ("after offline", "after warm-up", "fine-tuned", "control", "fine-tuned − control", "CFP − O2O")
"""The table's value columns (success in %, mean over seeds [95% bootstrap CI])."""


@dataclass(frozen=True)
class Study:
    """One study of the overview: its label, its report and (if run) the comparison with its control."""

    label: str
    report: Path
    control: Path | None


def read_spec(path: str | Path) -> tuple[str, list[Study]]:
    """The title and studies of an overview spec (paths relative to the spec's folder).

    :param path: the YAML spec
    :return: ``(title, studies)``
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"overview spec {str(path)!r} does not exist")
    spec = yaml.safe_load(path.read_text())
    if not isinstance(spec, dict) or not isinstance(spec.get("studies"), list) or not spec["studies"]:
        raise ValueError(f"{path}: an overview spec needs a non-empty 'studies' list")
    studies = []
    for i, item in enumerate(spec["studies"]):
        missing = {"label", "report"} - set(item or {})
        if missing:
            raise ValueError(f"{path}: study {i} lacks {sorted(missing)}")
        control = item.get("control")
        studies.append(
            Study(
                label=str(item["label"]),
                report=path.parent / item["report"] / "report.json",
                control=None if control is None else path.parent / control,
            )
        )
    return str(spec.get("title", "Overview")), studies


def _read_json(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: run experiments report / compare first")
    return json.loads(path.read_text())


def _cell(stat: dict[str, Any] | None) -> dict[str, float] | None:
    if stat is None:
        return None
    return {"mean": 100 * stat["mean"], "low": 100 * stat["ci"][0], "high": 100 * stat["ci"][1]}


def _format(cell: dict[str, float] | None, signed: bool) -> str:
    if cell is None:
        return "–"
    text = estimate(cell["mean"] / 100, (cell["low"] / 100, cell["high"] / 100), signed_pct if signed else pct)
    return text + ("*" if signed and (cell["low"] > 0 or cell["high"] < 0) else "")


def study_rows(study: Study) -> list[dict[str, Any]]:
    """One row per (task, method) of ``study``: each column of :data:`COLUMNS` as ``{mean, low, high}`` in % (or
    None where it does not apply or was not run).

    :param study: the study
    """
    report = _read_json(study.report)
    control_rows: dict[tuple[str, str], dict[str, Any]] = {}
    if study.control is not None:
        compare = _read_json(study.control)
        control_rows = {(row["task"], row["method"]): row for row in compare["rows"]}
    rows = []
    for task, methods in report["per_task"].items():
        differences = report.get("differences", {}).get(task, {})
        for method, stats in methods.items():
            cfp = registry.entry(method).paradigm == "cfp"
            control = control_rows.get((task, method))
            values = {
                "after offline": _cell(stats["offline"]),
                "after warm-up": _cell(stats["start"]) if cfp else None,
                "fine-tuned": _cell(stats["online"]),
                "control": _cell(control["b_mean"]) if control else None,
                "fine-tuned − control": _cell(control["difference"]) if control else None,
                "CFP − O2O": _cell(differences.get(method, {}).get("online")) if cfp else None,
            }
            rows.append({"study": study.label, "task": task, "method": method, "seeds": len(stats["seeds"]), **values})
    return rows


def overview_table(studies: list[Study]) -> pd.DataFrame:
    """Every study's rows (:func:`study_rows`) as one frame.

    :param studies: the studies, in the table's order
    """
    return pd.DataFrame([row for study in studies for row in study_rows(study)])


def overview_markdown(table: pd.DataFrame) -> str:
    """The table as Markdown: success in % as mean [95% CI]; differences signed, ``*`` where the CI excludes 0.

    :param table: :func:`overview_table`'s frame
    """
    rows = [
        [row["study"], display_name(row["method"]), str(row["seeds"])]
        + [_format(row[c], signed="−" in c) for c in COLUMNS]
        for row in table.to_dict(orient="records")
    ]
    return markdown(["study", "method", "seeds", *COLUMNS], rows)


def plot_overview(table: pd.DataFrame, title: str, path: Path) -> Path:
    """One row per (study, method): after offline (or warm-up), fine-tuned and control, each with its 95% CI.

    :param table: :func:`overview_table`'s frame
    :param title: the figure's title
    :param path: the PNG to write
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sb3_cfp.common.figures import save_figure

    marks = {"before fine-tuning": ("o", "tab:gray"), "fine-tuned": ("s", "tab:blue"), "control": ("D", "tab:orange")}
    fig, ax = plt.subplots(figsize=(9, 0.55 * len(table) + 1.6))  # a row of about 0.55 in. per method
    labels, seen = [], set()
    for y, (_, row) in enumerate(table.iterrows()):
        before = row["after warm-up"] if row["after warm-up"] is not None else row["after offline"]
        points = (("before fine-tuning", before), ("fine-tuned", row["fine-tuned"]), ("control", row["control"]))
        for offset, (name, cell) in zip((-0.22, 0.0, 0.22), points):
            if cell is None:
                continue
            marker, colour = marks[name]
            ax.errorbar(
                cell["mean"], y + offset, xerr=[[cell["mean"] - cell["low"]], [cell["high"] - cell["mean"]]],
                fmt=marker, color=colour, capsize=3, label=None if name in seen else name,
            )  # fmt: skip
            seen.add(name)
        labels.append(f"{row['study']}: {display_name(row['method'])}")
    ax.set_yticks(range(len(table)), labels)
    ax.invert_yaxis()
    ax.set_xlabel("success (%), mean over seeds with 95% bootstrap CI")
    ax.set_title(title)
    ax.grid(axis="x", alpha=0.3)
    ax.set_xlim(-2, 102)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.9 / (0.55 * len(table) + 1.6)), ncol=3, frameon=False)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return path


def write_overview(spec: str | Path, out: str | Path) -> pd.DataFrame:
    """Write ``overview.md``, ``overview.json`` and ``overview.png`` for the studies of ``spec`` into ``out``.

    :param spec: the overview spec (see the module docstring)
    :param out: the output folder
    :return: the table
    """
    title, studies = read_spec(spec)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = overview_table(studies)
    note = (
        "Success in %, mean over seeds [95% bootstrap CI]. After warm-up: CFP's fresh critic calibrated on the "
        "offline data (the figure's point before fine-tuning for CFP). Fine-tuned − control pairs each seed's "
        "fine-tuned run with its equal-updates control (the same number of updates on the offline data only); "
        "CFP − O2O compares the final success at equal online steps. `*`: the CI excludes 0. –: does not apply, "
        "or not run.\n"
    )
    (out / "overview.md").write_text(f"# {title}\n\n{note}\n{overview_markdown(table)}")
    (out / "overview.json").write_text(json.dumps(table.to_dict(orient="records"), indent=1) + "\n")
    plot_overview(table, title, out / "overview.png")
    return table
