"""The report's figures: success curves per task, IQM curves across tasks, performance profiles and ablations.

Every figure draws with rliable's plotting helpers from a report's numbers (:func:`~.analysis.analyse`), one colour
per method in the report's method order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_cfp.common.figures import DPI
from sb3_cfp.experiments.report.records import display_name, method_header


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend (figures are written to files, never shown)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def shared_data_label(report: dict[str, Any]) -> str:
    """The data label of the aggregated tasks when they share one, else a pointer to the per-task curves.

    :param report: the result of :func:`analyse`
    """
    labels = {report["data_labels"][task] for task in report["aggregate_tasks"]}
    return labels.pop() if len(labels) == 1 else "data differ per task (see the per-task curves)"


def _curve(ax: Any, curve: dict[str, Any], centre: str, method: str, colors: dict[str, Any], ylabel: str) -> None:
    """One method's curve against online steps with its 95% CI band (rliable's sample-efficiency plot).

    :param ax: the axes
    :param curve: ``steps``, the ``centre`` values, ``ci_low`` and ``ci_high``
    :param centre: the key of the line's values (``mean`` or ``iqm``)
    :param method: the method (its colour and legend name)
    :param colors: colour per method
    :param ylabel: the y-axis label
    """
    from rliable import plot_utils

    plot_utils.plot_sample_efficiency_curve(
        np.asarray(curve["steps"]),
        {method: np.asarray(curve[centre])},
        {method: np.asarray([curve["ci_low"], curve["ci_high"]])},
        algorithms=[method],
        colors=colors,
        ax=ax,
        xlabel="online env steps",
        ylabel=ylabel,
        labelsize="medium",
        ticklabelsize="medium",
    )


def plot_curves(report: dict[str, Any], path: Path, dpi: int = DPI) -> None:
    """Success vs online steps per task (mean over seeds, 95% CI band), one panel per task, titled with the task
    and what its data were (:func:`data_label`).

    :param report: the result of :func:`analyse`
    :param path: the PNG file
    :param dpi: resolution
    """

    plt = pyplot()
    tasks = report["tasks"]
    cols = min(4, len(tasks))
    rows = math.ceil(len(tasks) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(max(4.2 * cols, 7.0), 3.2 * rows + 0.6), squeeze=False)
    for ax, task in zip(axes.flat, tasks):
        methods = list(report["curves"][task])
        for method in methods:
            c = report["curves"][task][method]
            _curve(ax, c, "mean", method, _colors(report["methods"]), "success rate")
        ax.set_title(f"{task}\n{report['data_labels'][task]}", fontsize="medium")
        ax.set_ylim(-0.02, 1.02)
    for ax in list(axes.flat)[len(tasks) :]:
        ax.axis("off")
    legend_rows = _legend(fig, report["methods"], columns=2 if cols == 1 else 4)
    fig.tight_layout(rect=(0, 0, 1, 1 - (0.07 * legend_rows + 0.02) * 3.8 / (3.2 * rows + 0.6)))
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_aggregate_curves(
    report: dict[str, Any], path: Path, methods: Sequence[str] | None = None, dpi: int = DPI
) -> None:
    """IQM success across tasks vs online steps, with stratified-bootstrap 95% CI bands.

    :param report: the result of :func:`analyse`
    :param path: the PNG file
    :param methods: which methods (default: all)
    :param dpi: resolution
    """

    plt = pyplot()
    methods = list(methods or report["aggregate_curves"])
    fig, ax = plt.subplots(figsize=(6, 4))
    for method in methods:
        c = report["aggregate_curves"][method]
        _curve(
            ax, c, "iqm", method, _colors(report["methods"]), f"IQM success ({len(report['aggregate_tasks'])} tasks)"
        )
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(shared_data_label(report), fontsize="medium")
    _axis_legend(ax, methods, _colors(report["methods"]), [method_header(m) for m in methods])
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_profiles(report: dict[str, Any], path: Path, dpi: int = DPI) -> None:
    """rliable performance profiles of the final success rate.

    :param report: the result of :func:`analyse`
    :param path: the PNG file
    :param dpi: resolution
    """
    from rliable import plot_utils

    plt = pyplot()
    data = report["performance_profiles"]
    fig, ax = plt.subplots(figsize=(6, 4))
    methods = list(data["profiles"])
    plot_utils.plot_performance_profiles(
        {m: np.asarray(data["profiles"][m]) for m in methods},
        np.asarray(data["taus"]),
        performance_profile_cis={m: np.asarray([data["ci_low"][m], data["ci_high"][m]]) for m in methods},
        colors=_colors(report["methods"]),
        xlabel=r"final success rate $\tau$",
        ax=ax,
    )
    _axis_legend(ax, methods, _colors(report["methods"]), [method_header(m) for m in methods])
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_ablation(report: dict[str, Any], algo: str, path: Path, dpi: int = DPI) -> None:
    """One algorithm's settings: IQM curves across tasks (left) and final IQM with 95% CI per setting (right).

    :param report: the result of :func:`analyse`
    :param algo: the algorithm whose settings are compared
    :param path: the PNG file
    :param dpi: resolution
    """

    plt = pyplot()
    methods = [m for m in report["aggregate_curves"] if m.partition(" ")[0] == algo]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8))
    colors = _colors(methods)
    for method in methods:
        c = report["aggregate_curves"][method]
        _curve(left, c, "iqm", method, colors, "IQM success")
    left.set_ylim(-0.02, 1.02)
    _axis_legend(left, methods, colors, [_setting_name(m) for m in methods])
    points = [report["aggregates"][m]["online"]["iqm"] for m in methods]
    y = np.arange(len(methods))
    centre = np.array([p["point"] for p in points])
    low = centre - np.array([p["ci"][0] for p in points])
    high = np.array([p["ci"][1] for p in points]) - centre
    for i, method in enumerate(methods):
        right.errorbar(centre[i], y[i], xerr=[[low[i]], [high[i]]], fmt="o", color=colors[method], capsize=4, lw=2)
    right.set_yticks(y, [_setting_name(m) for m in methods], fontsize="medium")
    right.set_ylim(-0.5, len(methods) - 0.5)
    right.set_xlim(-0.02, 1.02)
    right.set_xlabel("final IQM success (95% CI)")
    fig.suptitle(f"{display_name(algo)}: {shared_data_label(report)}")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def _colors(methods: Sequence[str]) -> dict[str, Any]:
    import seaborn as sns

    palette = sns.color_palette("colorblind", max(len(methods), 1))
    return {m: palette[i % len(palette)] for i, m in enumerate(methods)}


def _axis_legend(ax: Any, methods: Sequence[str], colors: dict[str, Any], labels: Sequence[str]) -> None:
    from matplotlib.lines import Line2D

    handles = [Line2D([0], [0], color=colors[m], lw=2) for m in methods]
    ax.legend(handles, labels, fontsize="medium", loc="best")


def _legend(fig: Any, methods: Sequence[str], columns: int = 4) -> int:
    """A figure legend above the panels; returns its number of rows."""
    from matplotlib.lines import Line2D

    colors = _colors(methods)
    handles = [Line2D([0], [0], color=colors[m], lw=2) for m in methods]
    ncol = max(1, min(columns, len(methods)))
    fig.legend(handles, [method_header(m) for m in methods], loc="upper center", ncol=ncol, fontsize="medium")
    return math.ceil(len(methods) / ncol)


def _setting_name(method: str) -> str:
    return method.partition(" ")[2].strip("[]") or "default"


def ablation_algorithms(report: dict[str, Any]) -> list[str]:
    """Algorithms with more than one setting in the report.

    :param report: the result of :func:`analyse`
    """
    counts: dict[str, int] = {}
    for method in report["aggregate_curves"]:
        algo = method.partition(" ")[0]
        counts[algo] = counts.get(algo, 0) + 1
    return [a for a, n in counts.items() if n > 1]
