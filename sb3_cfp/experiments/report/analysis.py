"""Every number of a report (the content of ``report.json``), from the finished runs of a results directory.

Per task, the mean over seeds of each :data:`SEED_FIELDS` number and of the curve, with rliable's stratified
bootstrap CI; across the tasks every method completed, IQM and mean, curves, performance profiles and the
probability of improvement of each CFP method over its O2O sibling; the difference of final success to that sibling
per task; how often and how far fine-tuning fell below the plateau (:func:`run_dip`); and the compute spent.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from sb3_cfp import registry
from sb3_cfp.experiments.report.records import OFFLINE_ONLY_STEPS, Results, RunRecord, method_header
from sb3_cfp.experiments.report.stats import (
    DEFAULT_REPS,
    DEFAULT_SEED,
    difference_interval,
    interval,
    iqm_and_mean,
    mean_interval,
    per_point,
    random_state,
    seeded,
    too_few_seeds_note,
)

SEED_FIELDS: tuple[str, ...] = ("offline", "start", "online", "offline_return", "online_return", "gain", "gain_start")
"""Per-seed numbers whose mean and CI the report gives per task and method: the success after the offline phase,
at online step 0, after fine-tuning, the returns, and the paired gains ``online - offline`` and ``online - start``
(each seed's own difference, so the CI of the gain is that of a paired comparison)."""

DIP_LEVEL = 0.05
"""A run's worst fine-tuning point is significantly below its plateau when the one-sided Fisher exact test of the
two success counts, Bonferroni-corrected over the run's fine-tuning points, gives p below this."""

PROFILE_TAUS = np.linspace(0.0, 1.0, 51)
"""The success thresholds of the performance profiles."""


def score_matrix(results: Results, method: str, tasks: Sequence[str], field: str) -> np.ndarray:
    """(seeds x tasks) scores of a method; seeds in ascending order.

    :param results: the results
    :param method: a method name
    :param tasks: tasks, each with the same seeds for this method
    :param field: 'offline' or 'online'
    """
    columns = [[getattr(r, field) for r in results.select(method, task)] for task in tasks]
    return np.asarray(columns, dtype=float).T


def complete_tasks(results: Results, methods: Sequence[str]) -> tuple[list[str], list[str]]:
    """Tasks where every method has runs for the same, complete set of seeds; and the tasks left out.

    :param results: the results
    :param methods: the methods to compare
    """
    all_seeds = sorted({r.seed for r in results.runs})
    keep, dropped = [], []
    for task in results.tasks():
        ok = all([r.seed for r in results.select(m, task)] == all_seeds for m in methods)
        (keep if ok else dropped).append(task)
    return keep, dropped


def common_curve(runs: Sequence[RunRecord]) -> tuple[np.ndarray, np.ndarray]:
    """The online steps every run evaluated at, and the (runs x steps) success rates there.

    :param runs: runs of one method
    """
    steps = sorted(set.intersection(*(set(s for s, _ in r.curve) for r in runs)))
    values = np.asarray([[dict(r.curve)[s] for s in steps] for r in runs], dtype=float)
    return np.asarray(steps), values


def analyse(results: Results, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED) -> dict[str, Any]:
    """Every number of the report (the content of ``report.json``).

    :param results: the results
    :param reps: bootstrap replications
    :param seed: bootstrap generator seed (each estimate uses a fresh generator with this seed)
    """
    from rliable import metrics

    methods, tasks = results.methods(), results.tasks()
    per_task: dict[str, dict[str, Any]] = {task: {} for task in tasks}
    curves: dict[str, dict[str, Any]] = {task: {} for task in tasks}
    for method in methods:
        # one bootstrap per group of tasks with the same seeds and evaluation steps: resampling seeds within each
        # task (rliable's stratified bootstrap) gives every task's CI of offline / online / curve means at once
        groups: dict[tuple, list[str]] = {}
        for task in tasks:
            runs = results.select(method, task)
            if runs:
                steps, _ = common_curve(runs)
                groups.setdefault((tuple(r.seed for r in runs), tuple(steps.tolist())), []).append(task)
        for (seeds, steps), group in groups.items():
            cube = np.stack(
                [
                    np.concatenate(
                        [
                            np.asarray(
                                [
                                    [getattr(r, name) for name in SEED_FIELDS[:5]]
                                    + [r.online - r.offline, r.online - r.start]
                                    for r in results.select(method, task)
                                ]
                            ),
                            common_curve(results.select(method, task))[1],
                        ],
                        axis=1,
                    )
                    for task in group
                ],
                axis=1,
            )  # (seeds, tasks, 4 + steps)
            point, ci = interval(cube, lambda x: x.mean(axis=0).ravel(), reps, seed)
            point, low, high = (v.reshape(len(group), -1) for v in (point, ci[0], ci[1]))
            for i, task in enumerate(group):
                per_task[task][method] = {
                    "seeds": list(seeds),
                    **{
                        name: {"mean": float(point[i, j]), "ci": [float(low[i, j]), float(high[i, j])]}
                        for j, name in enumerate(SEED_FIELDS)
                    },
                }
                n = len(SEED_FIELDS)
                curves[task][method] = {
                    "steps": list(steps),
                    "mean": point[i, n:].tolist(),
                    "ci_low": low[i, n:].tolist(),
                    "ci_high": high[i, n:].tolist(),
                }
    kept, dropped = complete_tasks(results, methods)
    aggregates: dict[str, Any] = {}
    aggregate_curves: dict[str, Any] = {}
    profiles: dict[str, Any] = {}
    improvement: dict[str, Any] = {}
    if kept:
        for method in methods:
            aggregates[method] = {}
            for field in ("offline", "online"):
                point, ci = interval(score_matrix(results, method, kept, field), iqm_and_mean, reps, seed)
                aggregates[method][field] = {
                    "iqm": {"point": float(point[0]), "ci": [float(ci[0, 0]), float(ci[1, 0])]},
                    "mean": {"point": float(point[1]), "ci": [float(ci[0, 1]), float(ci[1, 1])]},
                }
            stacked = [common_curve(results.select(method, task)) for task in kept]
            steps = sorted(set.intersection(*(set(s.tolist()) for s, _ in stacked)))
            cube = np.stack(
                [np.stack([values[:, list(s).index(step)] for step in steps], axis=-1) for s, values in stacked],
                axis=1,
            )  # (seeds, tasks, steps)
            point, ci = interval(cube, per_point(metrics.aggregate_iqm), reps, seed)
            aggregate_curves[method] = {
                "steps": list(steps),
                "iqm": point.tolist(),
                "ci_low": ci[0].tolist(),
                "ci_high": ci[1].tolist(),
            }
        profiles = _profiles(results, methods, kept, reps, seed)
        improvement = _improvement(results, methods, kept, reps, seed)
    return {
        "grid": results.name,
        "methods": methods,
        "tasks": tasks,
        "data_labels": {
            task: "; ".join(sorted({r.data_label for r in results.runs if r.env_id == task})) for task in tasks
        },
        "seeds": sorted({r.seed for r in results.runs}),
        "bootstrap": {"reps": reps, "seed": seed, "method": "percentile", "confidence": 0.95},
        "per_task": per_task,
        "curves": curves,
        "aggregate_tasks": kept,
        "aggregate_tasks_dropped": dropped,
        "aggregates": aggregates,
        "aggregate_curves": aggregate_curves,
        "performance_profiles": profiles,
        "probability_of_improvement": improvement,
        "differences": _differences(results, methods, reps, seed),
        "dips": _dips(results, methods, reps, seed),
        "too_few_seeds": too_few_seeds_note(
            {f"{method_header(m)} on {task}": len(cells[m]["seeds"]) for task, cells in per_task.items() for m in cells}
        ),
        "compute": _compute(results, methods),
        "missing_runs": results.missing,
    }


def run_dip(run: RunRecord) -> dict[str, Any]:
    """The first and the worst point of a run's fine-tuning curve against its plateau (the success after the
    offline phase), and whether the worst lies significantly below it.

    The fine-tuning points are the online evaluations and, for CFP, the one after the warm-up (its critic is new from
    there on, so a dip the reset causes shows there); O2O's step-0 point is the plateau itself. ``p`` is the one-sided
    Fisher exact test that the worst point's success count is below the plateau's, times the number of points
    (Bonferroni: the worst of k noisy points is often low by chance), capped at 1; None when the record does not
    give the episode count.

    :param run: a finished run with an online phase
    """
    from scipy.stats import fisher_exact

    points = run.curve if registry.entry(run.algo).paradigm == "cfp" else run.curve[1:]
    steps, rates = [s for s, _ in points], [r for _, r in points]
    worst = int(np.argmin(rates))
    p = None
    if run.episodes > 0:
        n = run.episodes
        plateau, low = round(run.offline * n), round(rates[worst] * n)
        test = fisher_exact([[plateau, n - plateau], [low, n - low]], alternative="greater")
        p = min(1.0, float(test.pvalue) * len(points))
    return {
        "seed": run.seed,
        "plateau": run.offline,
        "first": rates[0],
        "first_step": steps[0],
        "worst": rates[worst],
        "worst_step": steps[worst],
        "p": p,
    }


def _dips(results: Results, methods: Sequence[str], reps: int, seed: int) -> dict[str, Any]:
    """Per task and method with an online phase: how often fine-tuning fell below the plateau, and how far."""
    out: dict[str, Any] = {}
    for task in results.tasks():
        for method in methods:
            runs = results.select(method, task)
            if not runs or runs[0].curve[-1][0] <= OFFLINE_ONLY_STEPS:
                continue
            rows = [run_dip(r) for r in runs]
            tested = [r for r in rows if r["p"] is not None]
            out.setdefault(task, {})[method] = {
                "runs": len(rows),
                "below": sum(r["worst"] < r["plateau"] for r in rows),
                "significant": sum(r["p"] < DIP_LEVEL for r in tested) if tested else None,
                "first_minus_plateau": mean_interval([r["first"] - r["plateau"] for r in rows], reps, seed),
                "worst_minus_plateau": mean_interval([r["worst"] - r["plateau"] for r in rows], reps, seed),
                "per_seed": rows,
            }
    return out


def _profiles(results: Results, methods: Sequence[str], tasks: Sequence[str], reps: int, seed: int) -> dict:
    from rliable import library as rly

    scores = {m: score_matrix(results, m, tasks, "online") for m in methods}
    with seeded(seed):
        profile, ci = rly.create_performance_profile(scores, PROFILE_TAUS, reps=reps)
    return {
        "taus": PROFILE_TAUS.tolist(),
        "profiles": {m: np.asarray(profile[m]).tolist() for m in methods},
        "ci_low": {m: np.asarray(ci[m])[0].tolist() for m in methods},
        "ci_high": {m: np.asarray(ci[m])[1].tolist() for m in methods},
    }


def cfp_pairs(methods: Sequence[str]) -> list[tuple[str, str]]:
    """(CFP method, its O2O sibling with the same setting) for every pair present.

    :param methods: method names
    """
    pairs = []
    for method in methods:
        algo, _, rest = method.partition(" ")
        if registry.entry(algo).paradigm != "cfp":
            continue
        sibling = registry.sibling(algo, "o2o").key
        candidate = f"{sibling} {rest}".strip() if rest else sibling
        if candidate in methods:
            pairs.append((method, candidate))
        elif sibling in methods:  # an ablation setting of CFP against the plain O2O baseline
            pairs.append((method, sibling))
    return pairs


def _improvement(results: Results, methods: Sequence[str], tasks: Sequence[str], reps: int, seed: int) -> dict:
    from rliable import library as rly
    from rliable import metrics

    out = {}
    for cfp, o2o in cfp_pairs(methods):
        x = score_matrix(results, cfp, tasks, "online")
        y = score_matrix(results, o2o, tasks, "online")
        with seeded(seed):
            point, ci = rly.get_interval_estimates(
                {"p": (x, y)}, metrics.probability_of_improvement, reps=reps, random_state=random_state(seed)
            )
        out[f"{cfp} > {o2o}"] = {"point": float(point["p"]), "ci": [float(ci["p"][0]), float(ci["p"][1])]}
    return out


def _compute(results: Results, methods: Sequence[str]) -> dict[str, Any]:
    """Wall time and updates per method and per paradigm; a shared offline phase counts once in each total.

    Offline phases copied in from another grid (``run --pretrained-from``) are totalled apart, under
    ``imported_offline_*``: that time was spent, and is reported, in the other grid. So is the part of a phase that
    continued a shorter one of another grid (``continued_offline_phases`` counts those phases).
    """

    def totals(runs: Sequence[RunRecord]) -> dict[str, Any]:
        seen: set[str] = set()
        out = dict.fromkeys(("offline_wall_s", "offline_updates", "warmup_wall_s", "warmup_updates"), 0.0)
        out.update(online_wall_s=0.0, online_updates=0.0, evaluation_wall_s=0.0)
        out.update(imported_offline_phases=0, imported_offline_wall_s=0.0, imported_offline_updates=0.0)
        imported_from: set[str] = set()
        for run in runs:
            compute = run.compute
            offline = compute.get("offline", {})
            if offline.get("computed_in") == "this run" or run.pretrain_key not in seen:
                seen.add(run.pretrain_key)
                prefix = ""
                if offline.get("from_grid"):
                    imported_from.add(str(offline["from_grid"]))
                    out["imported_offline_phases"] += 1
                    prefix = "imported_"
                wall, updates = offline.get("wall_s", 0.0), offline.get("updates", 0)
                earlier = offline.get("continued_from") or {}
                if not prefix and earlier.get("from_grid"):  # a shorter phase of another grid, continued here
                    imported_from.add(str(earlier["from_grid"]))
                    out["continued_offline_phases"] = out.get("continued_offline_phases", 0) + 1
                    out["imported_offline_wall_s"] += earlier["offline_wall_s"]
                    out["imported_offline_updates"] += earlier["offline_updates"]
                    wall, updates = wall - earlier["offline_wall_s"], updates - earlier["offline_updates"]
                out[f"{prefix}offline_wall_s"] += wall
                out[f"{prefix}offline_updates"] += updates
            for phase in ("warmup", "online"):
                out[f"{phase}_wall_s"] += compute.get(phase, {}).get("wall_s", 0.0)
                out[f"{phase}_updates"] += compute.get(phase, {}).get("updates", 0)
            out["evaluation_wall_s"] += compute.get("evaluation", {}).get("wall_s", 0.0)
        phases = len(seen) - out["imported_offline_phases"]  # computed in this grid
        return {"runs": len(runs), "offline_phases": phases, **out, "imported_from": sorted(imported_from)}

    per_method = {m: totals([r for r in results.runs if r.method == m]) for m in methods}
    per_paradigm = {
        p: totals([r for r in results.runs if registry.entry(r.algo).paradigm == p])
        for p in registry.PARADIGMS
        if any(registry.entry(r.algo).paradigm == p for r in results.runs)
    }
    return {"methods": per_method, "paradigms": per_paradigm}


def _differences(results: Results, methods: Sequence[str], reps: int, seed: int) -> dict[str, Any]:
    """Per task and CFP method: final success minus that of its O2O sibling at the same online steps."""
    out: dict[str, Any] = {}
    for task in results.tasks():
        for cfp, o2o in cfp_pairs(methods):
            a, b = results.select(cfp, task), results.select(o2o, task)
            if a and b:
                point, ci = difference_interval([r.online for r in a], [r.online for r in b], reps, seed)
                out.setdefault(task, {})[cfp] = {"vs": o2o, "online": {"mean": point, "ci": ci}}
    return out
