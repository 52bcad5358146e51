"""One grid against another, seed by seed: :func:`compare_results` pairs every run of grid A with the run of the same
method, task and seed in grid B, and :func:`compare_table` writes the comparison as markdown.

The use is a control grid: a study's success after fine-tuning against a grid that spends the same updates on the
offline data alone, or two grids at equal online steps (``online@<steps>``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sb3_cfp.experiments.report.records import Results, RunRecord, load_results, method_header
from sb3_cfp.experiments.report.stats import (
    DEFAULT_REPS,
    DEFAULT_SEED,
    mean_interval,
    paired_interval,
    too_few_seeds_note,
)
from sb3_cfp.experiments.report.tables import estimate, markdown, one_decimal, pct

COMPARE_FIELDS: tuple[str, ...] = ("offline", "start", "online", "offline_return", "online_return", "online@<steps>")
"""Per-run numbers :func:`compare_results` can set against each other; ``online@<steps>`` is the success on the
run's curve at that online step (e.g. ``online@10000``: two grids at equal online steps)."""


def run_field(run: RunRecord, field: str) -> float:
    """One number of a run, by :data:`COMPARE_FIELDS` name.

    :param run: the run
    :param field: ``offline``, ``start``, ``online``, ``offline_return``, ``online_return`` or ``online@<steps>``
    :raises ValueError: for an unknown field, or a step the run has no evaluation at
    """
    check_field(field)
    if field.startswith("online@"):
        steps = field.removeprefix("online@")
        points = dict(run.curve)
        if int(steps) not in points:
            raise ValueError(
                f"field {field!r}: run {run.method} {run.env_id} seed {run.seed} has no evaluation at online step "
                f"{steps} (it has {sorted(points)})"
            )
        return points[int(steps)]
    return float(getattr(run, field))


def check_field(field: str) -> str:
    """A :data:`COMPARE_FIELDS` name, checked.

    :param field: the name
    :raises ValueError: for an unknown field, or ``online@`` without a number of steps
    """
    if field.startswith("online@"):
        if not field.removeprefix("online@").isdigit():
            raise ValueError(f"field {field!r}: expected online@<online env steps>, e.g. online@10000")
    elif field not in COMPARE_FIELDS:
        raise ValueError(f"unknown field {field!r}; choose from {COMPARE_FIELDS}")


def compare_results(
    a_dir: str | Path,
    b_dir: str | Path,
    field_a: str = "online",
    field_b: str = "online",
    reps: int = DEFAULT_REPS,
    seed: int = DEFAULT_SEED,
) -> dict[str, Any]:
    """Set one number of every run of grid A against one number of the same (method, task, seed) in grid B.

    The use: a control grid. A study's success after fine-tuning (``field_a="online"``) against a control that
    spends the same updates on the offline data alone (``field_b="offline"``), seed by seed: each seed's two runs
    share their first offline updates, so the difference is paired.

    A method of A that B lacks (a setting of an ablation grid, e.g. ``fql_cfp [warmup_steps=0]``) is set against
    B's method of the same algorithm when B has exactly one (the study's setting the ablation varies); the row
    names it (``b_method``).

    :param a_dir: results directory of grid A
    :param b_dir: results directory of grid B
    :param field_a: the number of A's runs (one of :data:`COMPARE_FIELDS`)
    :param field_b: the number of B's runs
    :param reps: bootstrap replications
    :param seed: generator seed
    :return: per (method, task): the seeds, both numbers per seed, their means with CIs and the paired difference
    :raises ValueError: for an unknown field, or when the grids share no (method, task, seed)
    """
    check_field(field_a), check_field(field_b)
    a, b = load_results(a_dir), load_results(b_dir)
    rows = []
    for method in a.methods():
        method_b = _counterpart(method, a, b)
        for task in a.tasks():
            runs_b = {r.seed: r for r in b.select(method_b, task)} if method_b is not None else {}
            pairs = [(r, runs_b[r.seed]) for r in a.select(method, task) if r.seed in runs_b]
            if not pairs:
                continue
            va = np.array([run_field(ra, field_a) for ra, _ in pairs])
            vb = np.array([run_field(rb, field_b) for _, rb in pairs])
            diff, ci = paired_interval(va, vb, reps, seed)
            rows.append(
                {
                    "method": method,
                    "task": task,
                    "seeds": [ra.seed for ra, _ in pairs],
                    "a": [float(v) for v in va],
                    "b": [float(v) for v in vb],
                    "a_mean": mean_interval(va, reps, seed),
                    "b_mean": mean_interval(vb, reps, seed),
                    "difference": {"mean": diff, "ci": ci},
                    "a_higher": int((va > vb).sum()),
                    **({} if method_b == method else {"b_method": method_b}),
                }
            )
    if not rows:
        raise ValueError(f"{str(a_dir)!r} and {str(b_dir)!r} share no finished (method, task, seed)")
    return {
        "a": {"dir": str(a_dir), "grid": a.name, "field": field_a, "missing": a.missing},
        "b": {"dir": str(b_dir), "grid": b.name, "field": field_b, "missing": b.missing},
        "bootstrap": {"reps": reps, "seed": seed, "method": "percentile, over seeds"},
        "rows": rows,
    }


def _counterpart(method: str, a: Results, b: Results) -> str | None:
    """B's method to set against A's ``method``: the same one, or else B's only method of the same algorithm."""
    if method in b.methods():
        return method
    algo = next(r.algo for r in a.runs if r.method == method)
    same_algo = sorted({r.method for r in b.runs if r.algo == algo})
    return same_algo[0] if len(same_algo) == 1 else None


def compare_too_few_seeds(comparison: dict[str, Any]) -> str | None:
    """:func:`too_few_seeds_note` for the rows of :func:`compare_results`.

    :param comparison: its return value
    """
    rows = comparison["rows"]
    return too_few_seeds_note({f"{method_header(r['method'])} on {r['task']}": len(r["seeds"]) for r in rows})


def compare_table(comparison: dict[str, Any]) -> str:
    """The comparison of :func:`compare_results` as a markdown table (success rates in percent).

    :param comparison: its return value
    """
    a, b = comparison["a"], comparison["b"]
    percent = all(f in ("offline", "start", "online") or f.startswith("online@") for f in (a["field"], b["field"]))
    fmt = pct if percent else one_decimal
    cell = lambda e: estimate(e["mean"], e["ci"], fmt)  # noqa: E731
    header = [
        "method",
        "task",
        "seeds",
        f"A: {a['grid']} {a['field']}",
        f"B: {b['grid']} {b['field']}",
        "A − B (paired)",
        "A > B",
        "per seed (A / B)",
    ]
    rows = [
        [
            method_header(r["method"]) + (f" vs {method_header(r['b_method'])}" if "b_method" in r else ""),
            r["task"],
            str(len(r["seeds"])),
            cell(r["a_mean"]),
            cell(r["b_mean"]),
            cell(r["difference"]),
            f"{r['a_higher']}/{len(r['seeds'])}",
            ", ".join(f"{s}: {fmt(x)} / {fmt(y)}" for s, x, y in zip(r["seeds"], r["a"], r["b"])),
        ]
        for r in comparison["rows"]
    ]
    unit = "success rate in %" if percent else "mean return"
    note = f"\n({unit}; mean over seeds [95% bootstrap CI over seeds, {comparison['bootstrap']['reps']} reps])\n"
    few = compare_too_few_seeds(comparison)
    if few:
        note += f"\n**{few}**\n"
    title = f"# {a['grid']} ({a['field']}) against {b['grid']} ({b['field']}), seed by seed\n\n"
    return title + markdown(header, rows) + note
