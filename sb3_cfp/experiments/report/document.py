"""A report's files: :func:`write_report` analyses a results directory and writes ``report.md`` (every table and
figure), ``per_task.tex``, ``aggregates.tex``, ``report.json`` (every number) and the PNGs."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from sb3_cfp.common.figures import DPI
from sb3_cfp.experiments.report.analysis import analyse
from sb3_cfp.experiments.report.plots import (
    ablation_algorithms,
    plot_ablation,
    plot_aggregate_curves,
    plot_curves,
    plot_profiles,
)
from sb3_cfp.experiments.report.records import display_name, load_results, method_header, refuse_mixed_data
from sb3_cfp.experiments.report.stats import DEFAULT_REPS, DEFAULT_SEED
from sb3_cfp.experiments.report.tables import (
    aggregates_table,
    dip_table,
    markdown,
    per_task_table,
    phase_table,
    return_table,
)


def write_report(
    results_dir: str | Path,
    out: str | Path,
    reps: int = DEFAULT_REPS,
    seed: int = DEFAULT_SEED,
    dpi: int = DPI,
    allow_mixed_data: bool = False,
) -> dict[str, Any]:
    """Write the report of a results directory into ``out`` (created; existing report files are replaced).

    :param results_dir: the results directory
    :param out: the report directory
    :param reps: bootstrap replications
    :param seed: bootstrap generator seed
    :param dpi: resolution of the PNGs
    :param allow_mixed_data: report runs of one task that trained on different data files (see
        :func:`refuse_mixed_data`)
    :return: the numbers (also written to ``report.json``)
    :raises ValueError: when the directory has no finished run
    :raises MixedDataError: when runs of one task trained on different data, unless ``allow_mixed_data``
    """
    results = load_results(results_dir)
    if not results.runs:
        raise ValueError(f"{str(results_dir)!r} has no finished run to report ({len(results.missing)} unfinished)")
    if not allow_mixed_data:
        refuse_mixed_data(results)
    report = analyse(results, reps=reps, seed=seed)
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "report.json").write_text(json.dumps(report, indent=1) + "\n")
    (folder / "per_task.tex").write_text(per_task_table(report, latex=True))
    figures = {"curves_per_task.png": "Success rate vs online steps, per task (mean over seeds, 95% CI)"}
    plot_curves(report, folder / "curves_per_task.png", dpi)
    if report["aggregates"]:
        (folder / "aggregates.tex").write_text(aggregates_table(report, latex=True))
        if len(report["aggregate_tasks"]) > 1:
            plot_aggregate_curves(report, folder / "curves_aggregate.png", dpi=dpi)
            figures["curves_aggregate.png"] = "IQM success across tasks vs online steps (stratified bootstrap CI)"
            plot_profiles(report, folder / "performance_profile.png", dpi)
            figures["performance_profile.png"] = "Performance profiles of the final success rate"
        for algo in ablation_algorithms(report):
            name = f"ablation_{algo}.png"
            plot_ablation(report, algo, folder / name, dpi)
            figures[name] = f"{display_name(algo)}: settings compared (IQM across tasks)"
    (folder / "report.md").write_text(_markdown_report(report, figures))
    return report


def _continued(compute: dict[str, Any]) -> str:
    count = compute.get("continued_offline_phases")
    return f" and the earlier part of {count} continued here" if count else ""


def _markdown_report(report: dict[str, Any], figures: dict[str, str]) -> str:
    boot = report["bootstrap"]
    lines = [
        f"# Report: {report['grid']}",
        "",
        f"{len(report['tasks'])} tasks, {len(report['methods'])} methods, seeds {report['seeds']}. Success rates in %; "
        f"brackets: 95% percentile bootstrap CIs over seeds (rliable, {boot['reps']} replications, seed "
        f"{boot['seed']}).",
        "",
        *([f"**{report['too_few_seeds']}**", ""] if report.get("too_few_seeds") else []),
        "## Success after offline pretraining → after online fine-tuning, per task",
        "",
        "▲ / ▼: the CFP variant's final-success CI lies entirely above / below that of its O2O sibling.",
        "",
        per_task_table(report),
        "## Every phase, the gain of fine-tuning and CFP against O2O, per task",
        "",
        "Success in %, mean over seeds [95% bootstrap CI]. The gain is each seed's own difference (paired); "
        '"final − O2O sibling" compares the final success of independent runs at the same online steps. `*`: the '
        "CI excludes 0. A method whose runs stop after one online step (a control that trains offline only) has no "
        "fine-tuning columns.",
        "",
        phase_table(report),
        "Mean episode return, after offline pretraining → after online fine-tuning:",
        "",
        return_table(report),
    ]
    if report.get("dips"):
        lines += [
            "## Dips below the plateau",
            "",
            "Each run's fine-tuning points (the online evaluations and, for CFP, the one after its warm-up) against "
            "its success after the offline phase. *Significantly below*: the worst point's success count, by a "
            "one-sided Fisher exact test against the offline count, Bonferroni-corrected over the run's points, "
            "p < 0.05. "
            "Differences in points, mean over seeds [95% bootstrap CI].",
            "",
            dip_table(report),
        ]
    if report["aggregates"]:
        lines += [
            f"## Aggregates over {len(report['aggregate_tasks'])} tasks (rliable: stratified bootstrap over seeds)",
            "",
            aggregates_table(report),
        ]
        if report["aggregate_tasks_dropped"]:
            lines += [f"Left out (incomplete seeds): {', '.join(report['aggregate_tasks_dropped'])}.", ""]
        if report["probability_of_improvement"]:
            lines += [
                "### Probability of improvement (final success)",
                "",
                markdown(["Comparison", "P(X > Y) [95% CI]"], _improvement_rows(report["probability_of_improvement"])),
            ]
    lines += [
        "## Compute",
        "",
        "Wall time (s) and updates summed over the runs of each method; a shared offline phase counts once.",
        "",
    ]
    header = ["", "runs", "offline phases", "offline s", "offline updates", "warm-up s", "warm-up updates", "online s"]

    def row(name: str, c: dict[str, Any]) -> list[str]:
        return [
            name,
            str(c["runs"]),
            str(c["offline_phases"]),
            f"{c['offline_wall_s']:.1f}",
            str(int(c["offline_updates"])),
            f"{c['warmup_wall_s']:.1f}",
            str(int(c["warmup_updates"])),
            f"{c['online_wall_s']:.1f}",
        ]

    compute = report["compute"]
    rows = [row(method_header(m), c) for m, c in compute["methods"].items()]
    rows += [row(f"all {p.upper()} runs", c) for p, c in compute["paradigms"].items()]
    lines += [markdown(header, rows)]
    imported = [
        (m, c)
        for m, c in compute["methods"].items()
        if c.get("imported_offline_phases") or c.get("continued_offline_phases")
    ]
    if imported:
        lines += [
            "Offline phases copied from another grid (`run --pretrained-from`) are not in the table (neither their "
            "count nor their time): they were computed, and are reported, there. Nor is the earlier part of a phase "
            "that continued a shorter one of another grid (the table counts the updates run here).",
            "",
            *(
                f"- {method_header(m)}: {c['imported_offline_phases']} offline phase(s){_continued(c)} from "
                f"{', '.join(f'`{g}`' for g in c['imported_from'])}, {c['imported_offline_wall_s']:.1f} s, "
                f"{int(c['imported_offline_updates'])} updates"
                for m, c in imported
            ),
            "",
        ]
    lines += ["## Figures", ""]
    for name, caption in figures.items():
        lines += [f"**{caption}**", "", f"![{caption}]({name})", ""]
    if report["missing_runs"]:
        lines += ["## Runs not included", ""]
        lines += [f"- `{run}`: {reason}" for run, reason in sorted(report["missing_runs"].items())]
        lines.append("")
    return "\n".join(lines)


def _improvement_rows(improvement: dict[str, Any]) -> list[list[str]]:
    """``[X > Y, P [CI]]`` per comparison of :func:`~.analysis.analyse`'s ``probability_of_improvement``."""
    rows = []
    for name, value in improvement.items():
        x, _, y = name.partition(" > ")
        rows.append(
            [
                f"{method_header(x)} > {method_header(y)}",
                f"{value['point']:.2f} [{value['ci'][0]:.2f}, {value['ci'][1]:.2f}]",
            ]
        )
    return rows
