"""The report's tables: the paper-style per-task table, every phase per task, returns, and the aggregates.

Each table is built as rows of formatted cells; LaTeX comes from :meth:`pandas.DataFrame.to_latex` (booktabs), markdown
from :func:`markdown`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from sb3_cfp import registry
from sb3_cfp.experiments.report.analysis import cfp_pairs
from sb3_cfp.experiments.report.records import OFFLINE_ONLY_STEPS, method_header


def pct(value: float) -> str:
    """A success rate in percent, one decimal.

    :param value: the rate in [0, 1]
    """
    return f"{100 * value:.1f}"


def signed_pct(value: float) -> str:
    """A difference of success rates in percentage points, signed, one decimal.

    :param value: the difference in [-1, 1]
    """
    return f"{100 * value:+.1f}"


def one_decimal(value: float) -> str:
    """A number (a return) with one decimal.

    :param value: the number
    """
    return f"{value:.1f}"


def estimate(value: float, ci: Sequence[float], fmt: Callable[[float], str] = pct) -> str:
    """``value [low, high]``, each number written by ``fmt``.

    :param value: the point estimate
    :param ci: its interval ``[low, high]``
    :param fmt: how a number is written
    """
    return f"{fmt(value)} [{fmt(ci[0])}, {fmt(ci[1])}]"


def has_online_phase(report: dict[str, Any], task: str, method: str) -> bool:
    """Whether ``method``'s runs on ``task`` went past :data:`OFFLINE_ONLY_STEPS` online steps.

    :param report: the result of :func:`analyse`
    :param task: the task
    :param method: the method
    """
    steps = report["curves"].get(task, {}).get(method, {}).get("steps", [])
    return bool(steps) and steps[-1] > OFFLINE_ONLY_STEPS


def _cell(entry: dict[str, Any], latex: bool = False, online: bool = True) -> str:
    off, on = entry["offline"], entry["online"]
    if latex:
        fmt = lambda s: f"{pct(s['mean'])}\\,{{\\scriptsize[{pct(s['ci'][0])}, {pct(s['ci'][1])}]}}"  # noqa: E731
        return f"{fmt(off)} $\\rightarrow$ {fmt(on)}" if online else f"{fmt(off)} (offline only)"
    text = estimate(off["mean"], off["ci"])
    return f"{text} → {estimate(on['mean'], on['ci'])}" if online else f"{text} (offline only)"


def significance(cfp: dict[str, Any], o2o: dict[str, Any]) -> str:
    """'better' / 'worse' when the 95% CIs of the final success of CFP and O2O do not overlap, else ''.

    :param cfp: the CFP entry of a task
    :param o2o: the O2O entry of the same task
    """
    if cfp["online"]["ci"][0] > o2o["online"]["ci"][1]:
        return "better"
    if cfp["online"]["ci"][1] < o2o["online"]["ci"][0]:
        return "worse"
    return ""


def _task_by_method(report: dict[str, Any], cell: Callable[[str, str, dict[str, Any]], str]) -> list[list[str]]:
    """Rows of a task × method table: the task, then ``cell(task, method, entry)`` per method (``--`` where the
    method has no entry for the task).

    :param report: the result of :func:`analyse`
    :param cell: the text of one method's cell
    """
    rows = []
    for task in report["tasks"]:
        entries = report["per_task"][task]
        cells = (cell(task, m, e) if (e := entries.get(m)) is not None else "--" for m in report["methods"])
        rows.append([task, *cells])
    return rows


def per_task_table(report: dict[str, Any], latex: bool = False) -> str:
    """The paper-style table: one row per task, one column per method, ``offline → online`` success (%).

    A CFP cell is marked ▲ (LaTeX: bold) when its final-success CI lies above its O2O sibling's and ▼ (italic)
    when below.

    :param report: the result of :func:`analyse`
    :param latex: LaTeX instead of markdown
    """
    methods = report["methods"]
    pairs = dict(cfp_pairs(methods))
    header = ["Task", *[method_header(m) for m in methods]]

    def cell(task: str, method: str, entry: dict[str, Any]) -> str:
        online = has_online_phase(report, task, method)
        text = _cell(entry, latex, online)
        mark = ""
        if online and method in pairs and pairs[method] in report["per_task"][task]:
            mark = significance(entry, report["per_task"][task][pairs[method]])
        if latex:
            return f"\\textbf{{{text}}}" if mark == "better" else f"\\textit{{{text}}}" if mark == "worse" else text
        return text + (" ▲" if mark == "better" else " ▼" if mark == "worse" else "")

    rows = _task_by_method(report, cell)
    if latex:
        return latex_table(header, rows, "l" + "c" * len(methods))
    return markdown(header, rows)


def phase_table(report: dict[str, Any]) -> str:
    """Per task and method: success (%) after the offline phase, after the warm-up (CFP), after fine-tuning, the
    paired gain of fine-tuning, and the difference to the O2O sibling; means over seeds with 95% CIs (markdown).

    A gain or difference is marked ``*`` when its CI excludes zero. A method without an online phase
    (:func:`has_online_phase`) gets ``–`` in the three fine-tuning columns.

    :param report: the result of :func:`analyse`
    """

    def fmt(entry: dict[str, Any], signed: bool = False) -> str:
        low, high = entry["ci"]
        text = estimate(entry["mean"], entry["ci"], signed_pct if signed else pct)
        return text + (" *" if signed and (low > 0 or high < 0) else "")

    header = [
        "Task",
        "Method",
        "seeds",
        "after offline",
        "after warm-up",
        "after fine-tuning",
        "gain (fine-tuning − offline)",
        "final − O2O sibling",
    ]
    rows = []
    for task in report["tasks"]:
        for method in report["methods"]:
            entry = report["per_task"][task].get(method)
            if entry is None:
                continue
            cfp = registry.entry(method.partition(" ")[0]).paradigm == "cfp"
            difference = report.get("differences", {}).get(task, {}).get(method)
            online = has_online_phase(report, task, method)
            rows.append(
                [
                    task,
                    method_header(method),
                    str(len(entry["seeds"])),
                    fmt(entry["offline"]),
                    fmt(entry["start"]) if cfp else "–",
                    fmt(entry["online"]) if online else "– (no online phase)",
                    fmt(entry["gain"], signed=True) if online else "–",
                    fmt(difference["online"], signed=True) if difference and online else "–",
                ]
            )
    return markdown(header, rows)


def return_table(report: dict[str, Any]) -> str:
    """Mean episode return ``offline → online`` per task and method, with 95% CIs (markdown).

    :param report: the result of :func:`analyse`
    """
    methods = report["methods"]

    def cell(task: str, method: str, entry: dict[str, Any]) -> str:
        off, on = entry["offline_return"], entry["online_return"]
        return f"{estimate(off['mean'], off['ci'], one_decimal)} → {estimate(on['mean'], on['ci'], one_decimal)}"

    rows = _task_by_method(report, cell)
    return markdown(["Task", *[method_header(m) for m in methods]], rows)


def dip_table(report: dict[str, Any]) -> str:
    """Per task and method with an online phase: runs whose fine-tuning fell below the plateau, significantly so,
    and the first and worst points minus the plateau (markdown; :func:`~.analysis.run_dip`).

    :param report: the result of :func:`analyse`
    """
    header = ["Task", "Method", "runs", "any point below", "significantly below", "first point − plateau",
              "worst point − plateau"]  # fmt: skip
    rows = []
    for task, cells in report.get("dips", {}).items():
        for method, d in cells.items():
            first, worst = d["first_minus_plateau"], d["worst_minus_plateau"]
            rows.append(
                [
                    task,
                    method_header(method),
                    str(d["runs"]),
                    str(d["below"]),
                    "–" if d["significant"] is None else str(d["significant"]),
                    estimate(first["mean"], first["ci"], signed_pct),
                    estimate(worst["mean"], worst["ci"], signed_pct),
                ]
            )
    return markdown(header, rows)


def aggregates_table(report: dict[str, Any], latex: bool = False) -> str:
    """IQM and mean (%) with 95% CIs per method, after the offline phase and after online fine-tuning.

    :param report: the result of :func:`analyse`
    :param latex: LaTeX instead of markdown
    """
    header = ["Method", "IQM offline", "IQM online", "Mean offline", "Mean online"]
    rows = []
    for method, entry in report["aggregates"].items():
        cells = [method_header(method)]
        for metric in ("iqm", "mean"):
            for field in ("offline", "online"):
                value = entry[field][metric]
                cells.append(estimate(value["point"], value["ci"]))
        rows.append(cells)  # IQM offline, IQM online, mean offline, mean online: the header order
    if latex:
        return latex_table(header, rows, "lcccc")
    return markdown(header, rows)


def latex_escape(text: str) -> str:
    """``text`` with the LaTeX specials of task and method names escaped (``_``, ``&``, ``%``).

    :param text: a name
    """
    return text.replace("_", "\\_").replace("&", "\\&").replace("%", "\\%")


def latex_table(header: Sequence[str], rows: Sequence[Sequence[str]], column_format: str) -> str:
    """A booktabs tabular (:meth:`pandas.DataFrame.to_latex`) of cells already in LaTeX, but for the header and the
    first column: names, escaped here (:func:`latex_escape`).

    :param header: the column names
    :param rows: the rows, each a name and LaTeX cells
    :param column_format: the tabular's column specification (``lcc``)
    """
    import pandas as pd

    frame = pd.DataFrame([[latex_escape(r[0]), *r[1:]] for r in rows], columns=[latex_escape(h) for h in header])
    return frame.to_latex(index=False, escape=False, column_format=column_format)


def markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A markdown pipe table, one line per row.

    Not :meth:`pandas.DataFrame.to_markdown`: its writer (tabulate) pads every column to its widest cell and its rule
    line with it, where these tables keep each row as short as its cells.

    :param header: the column names
    :param rows: the rows of cells
    """
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"
