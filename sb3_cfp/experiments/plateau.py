"""The offline plateau: offline learning curves (``evaluation.offline_every``), the plateau rule, a table and a figure.

A grid whose offline phase records a curve (``offline_curve.json`` in ``pretrained/<key>/`` or in a run's folder)
answers "does more offline training still help?". The rule applied here, per method and task, over the seeds that
have the whole curve:

- the **plateau** is the first evaluated update count ``u`` from which no later point is significantly higher: for
  every later point ``v`` the 95% percentile-bootstrap interval (over seeds, paired by seed) of
  ``success(v) - success(u)`` reaches 0 or lies below it;
- the curve **has plateaued** within its budget when that ``u`` lies in the first two thirds of the budget, i.e. the
  last third of the budget brought no significant rise, **and** success at ``u`` is significantly above zero (its
  interval's lower end is above 0). A curve that stays near zero has no significant rise for want of power, not
  because training stopped helping; it gets the verdict "no: at the floor".

With fewer than 3 seeds no interval is computed and the table says so: the rule needs at least 3.

Curves of one task trained on different data (the files' SHA-256, as the runs record them) are refused, as the
report refuses them, unless ``allow_mixed_data``; then the report lists which seeds saw which version.

``python -m sb3_cfp.experiments plateau RESULTS_DIR --out DIR`` writes ``plateau.md``, ``plateau.json`` and
``offline_curves.png``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sb3_cfp.experiments.report.stats import DEFAULT_REPS, mean_interval, paired_interval
from sb3_cfp.experiments.report.tables import estimate, markdown, pct, signed_pct

MIN_SEEDS = 3
"""Seeds the plateau rule needs (fewer: the table gives the curve without a verdict)."""


def _curve_sources(root: Path) -> list[tuple[Path, dict[str, Any], str]]:
    """``(offline_curve.json, the config it belongs to, its data version)`` of every curve: a shared offline
    phase's (``pretrained/<key>/``, described by its ``pretrain.json``) and a run's own (beside its ``config.json``;
    its data are in its ``evaluations.json`` once it has one)."""
    sources = []
    for path in sorted((root / "pretrained").glob("*/offline_curve.json")):
        status = json.loads((path.parent / "pretrain.json").read_text())
        sources.append((path, status["pretrain_config"], data_version(status.get("data"))))
    for path in sorted((root / "runs").rglob("offline_curve.json")):
        record = path.parent / "evaluations.json"
        files = json.loads(record.read_text()).get("data") if record.is_file() else None
        sources.append((path, json.loads((path.parent / "config.json").read_text())["config"], data_version(files)))
    return sources


def data_version(files: list[dict[str, Any]] | None) -> str:
    """A short name of the data a curve was trained on: the first 12 hex digits of each file's SHA-256 ("" when the
    record predates data records).

    :param files: the ``data`` field of a pretraining or run record (``path``, ``bytes``, ``sha256`` per file)
    """
    return ", ".join(str(f["sha256"])[:12] for f in files or [])


def load_offline_curves(results_dir: str | Path) -> pd.DataFrame:
    """Every offline curve point of a results directory, one row per (offline phase, update count).

    A shared offline phase's curve is read as soon as that phase has a point, before any of its runs started.

    :param results_dir: a results directory of ``experiments run``
    :return: columns ``algo``, ``paradigm``, ``env_id``, ``seed``, ``offline_updates``, ``success_rate``,
        ``episodes``, ``source`` (the curve's folder, relative to ``results_dir``), ``data`` (:func:`data_version`)
    """
    from sb3_cfp import registry

    root = Path(results_dir)
    rows: list[dict[str, Any]] = []
    for path, config, data in _curve_sources(root):
        paradigm = registry.algorithm_class(config["algo"]).paradigm
        for point in json.loads(path.read_text())["points"]:
            rows.append(
                {
                    "algo": config["algo"],
                    "paradigm": paradigm,
                    "env_id": config["env_id"],
                    "seed": int(config["seed"]),
                    "offline_updates": int(point["offline_updates"]),
                    "success_rate": float(point["success_rate"]),
                    "episodes": int(point["episodes"]),
                    "source": str(path.parent.relative_to(root)),
                    "data": data,
                }
            )
    columns = ["algo", "paradigm", "env_id", "seed", "offline_updates", "success_rate", "episodes", "source", "data"]
    return pd.DataFrame(rows, columns=columns)


def paired_rise_interval(later: np.ndarray, earlier: np.ndarray, seed: int = 0) -> tuple[float, float, float]:
    """Mean of ``later - earlier`` over seeds and its 95% percentile-bootstrap interval (the report's
    :func:`~sb3_cfp.experiments.report.stats.paired_interval`, :data:`~sb3_cfp.experiments.report.stats.DEFAULT_REPS`
    resamples).

    :param later: success per seed at the later point
    :param earlier: success per seed at the earlier point (same seed order)
    :param seed: seed of the resampling
    """
    mean, (low, high) = paired_interval(later, earlier, DEFAULT_REPS, seed)
    return mean, low, high


def plateau_of(curves: pd.DataFrame) -> dict[str, Any]:
    """The plateau of one method on one task (the rule of the module docstring).

    :param curves: the rows of one ``(algo, env_id)`` of :func:`load_offline_curves`
    :return: ``seeds``, ``points`` (update counts), ``mean`` / ``low`` / ``high`` success per point (95% percentile
        bootstrap over seeds), ``plateau`` (update count, None below :data:`MIN_SEEDS`), ``plateaued`` (bool or
        None), ``rise_last_third`` (mean, low, high of the last point minus the point at two thirds of the budget),
        ``at_floor`` (success at the plateau point not significantly above zero; None without a plateau rule)
    """
    table = curves.pivot_table(index="seed", columns="offline_updates", values="success_rate")
    table = table.dropna(axis=0)  # seeds with the whole curve only
    points = [int(p) for p in table.columns]
    values = table.to_numpy()
    result: dict[str, Any] = {"seeds": int(len(table)), "points": points}
    means, lows, highs = [], [], []
    for column in values.T:
        entry = mean_interval(column, DEFAULT_REPS, 0) if len(column) else {"mean": math.nan, "ci": [math.nan] * 2}
        means.append(entry["mean"])
        lows.append(entry["ci"][0])
        highs.append(entry["ci"][1])
    result.update(mean=means, low=lows, high=highs, plateau=None, plateaued=None, rise_last_third=None, at_floor=None)
    if len(table) < MIN_SEEDS or not points:
        return result
    for i, start in enumerate(points):
        if all(paired_rise_interval(values[:, j], values[:, i])[1] <= 0.0 for j in range(i + 1, len(points))):
            result["plateau"] = start
            break
    budget = points[-1]
    third = min(range(len(points)), key=lambda k: abs(points[k] - 2 * budget / 3))
    result["rise_last_third"] = list(paired_rise_interval(values[:, -1], values[:, third]))
    at = points.index(result["plateau"]) if result["plateau"] is not None else None
    result["at_floor"] = at is not None and not lows[at] > 0.0
    result["plateaued"] = at is not None and result["plateau"] <= 2 * budget / 3 and not result["at_floor"]
    return result


def data_versions(curves: pd.DataFrame) -> dict[str, dict[str, list[str]]]:
    """Per task, which curves (``"<algo> seed <s>"``) were trained on which data version (:func:`data_version`).

    :param curves: :func:`load_offline_curves`'s table
    """
    versions: dict[str, dict[str, list[str]]] = {}
    for (env_id, data, algo, seed), _ in curves.groupby(["env_id", "data", "algo", "seed"], sort=True):
        versions.setdefault(env_id, {}).setdefault(data, []).append(f"{algo} seed {seed}")
    return versions


def mixed_data_versions(curves: pd.DataFrame) -> dict[str, dict[str, list[str]]]:
    """:func:`data_versions` of the tasks whose curves were trained on more than one data version.

    :param curves: :func:`load_offline_curves`'s table
    """
    return {task: found for task, found in data_versions(curves).items() if len(found) > 1}


def describe_versions(found: dict[str, list[str]], prefix: str = "") -> str:
    """``"<prefix><version>: <curves>; ..."`` for one task's data versions (unrecorded data named so).

    :param found: one task's entry of :func:`data_versions`
    :param prefix: written before each version
    """
    return "; ".join(f"{prefix}{version or '(unrecorded)'}: {', '.join(who)}" for version, who in found.items())


def check_one_data_version(mixed: dict[str, dict[str, list[str]]], name: str) -> None:
    """Refuse curves of one task trained on different data.

    :param mixed: :func:`mixed_data_versions` of the curves
    :param name: the results directory, for the message
    :raises MixedDataError: naming the task and the curves of each version
    """
    from sb3_cfp.experiments.report.records import MixedDataError

    if mixed:
        problems = " | ".join(f"{task}: {describe_versions(found, 'data ')}" for task, found in mixed.items())
        raise MixedDataError(
            f"{name}: offline curves trained on different data would be reported together: {problems}. "
            "Rerun them on one version, or pass --allow-mixed-data (allow_mixed_data=True) to report them anyway"
        )


def analyse_plateaus(curves: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """:func:`plateau_of` for every ``(env_id, algo)`` of ``curves``, keyed ``"<env_id>/<algo>"``.

    :param curves: :func:`load_offline_curves`'s table
    """
    return {
        f"{env_id}/{algo}": {"env_id": env_id, "algo": algo, **plateau_of(group)}
        for (env_id, algo), group in curves.groupby(["env_id", "algo"], sort=True)
    }


def plateau_markdown(analysis: dict[str, dict[str, Any]]) -> str:
    """The plateau table: per task and method, success per point (mean [95% CI]; one seed: no CI) and the verdict.

    :param analysis: :func:`analyse_plateaus`'s result
    """
    header = [
        "task",
        "method",
        "seeds",
        "success % at each offline update count (mean [95% CI])",
        "plateau",
        "last third: rise (points)",
        "plateaued",
    ]
    rows = []
    for entry in analysis.values():
        curve = "; ".join(
            f"{p // 1000}k: " + (estimate(m, (lo, hi)) if entry["seeds"] >= 2 else pct(m))
            for p, m, lo, hi in zip(entry["points"], entry["mean"], entry["low"], entry["high"])
        )
        if entry["plateau"] is None and entry["seeds"] < MIN_SEEDS:
            verdict, plateau, rise = f"too few seeds ({entry['seeds']} < {MIN_SEEDS})", "–", "–"
        else:
            plateau = "none" if entry["plateau"] is None else f"{entry['plateau'] // 1000}k"
            mean, low, high = entry["rise_last_third"]
            rise = estimate(mean, (low, high), signed_pct)
            verdict = "yes" if entry["plateaued"] else "no: at the floor" if entry.get("at_floor") else "no"
        rows.append([entry["env_id"], entry["algo"], str(entry["seeds"]), curve, plateau, rise, verdict])
    return markdown(header, rows)


def plot_offline_curves(curves: pd.DataFrame, analysis: dict[str, dict[str, Any]], path: Path) -> None:
    """Success against offline updates per task (one panel each), mean and 95% CI band per method.

    :param curves: :func:`load_offline_curves`'s table
    :param analysis: :func:`analyse_plateaus`'s result
    :param path: the PNG to write
    """
    from sb3_cfp.common.figures import save_figure
    from sb3_cfp.experiments.report.plots import pyplot

    plt = pyplot()
    tasks = sorted(curves["env_id"].unique())
    fig, axes = plt.subplots(1, len(tasks), figsize=(max(7.5, 6.0 * len(tasks)), 4.6), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        for entry in (e for e in analysis.values() if e["env_id"] == task):
            x = np.asarray(entry["points"]) / 1000
            seeds = f"{entry['seeds']} seed{'s' if entry['seeds'] != 1 else ''}"
            (line,) = ax.plot(x, 100 * np.asarray(entry["mean"]), marker="o", label=f"{entry['algo']} ({seeds})")
            ax.fill_between(
                x, 100 * np.asarray(entry["low"]), 100 * np.asarray(entry["high"]), alpha=0.2, color=line.get_color()
            )
            if entry["plateau"] is not None:
                ax.axvline(entry["plateau"] / 1000, color=line.get_color(), linestyle=":", linewidth=1.5)
        ax.set_title(task, fontsize=12)
        ax.set_xlabel("offline updates (thousands)", fontsize=11)
        ax.set_ylabel("success rate (%)", fontsize=11)
        ax.tick_params(labelsize=10)
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=10)
    fig.suptitle("Offline learning curves: mean, 95% CI over seeds (dotted: plateau)", fontsize=12)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def write_plateau_report(
    results_dir: str | Path, out: str | Path, allow_mixed_data: bool = False
) -> dict[str, dict[str, Any]]:
    """Write ``plateau.md``, ``plateau.json`` and ``offline_curves.png`` for a results directory.

    :param results_dir: a results directory whose grid sets ``evaluation.offline_every``
    :param out: the report directory (created)
    :param allow_mixed_data: report curves of one task trained on different data side by side (the report then
        lists the versions, and ``plateau.json`` holds them under ``"data versions"``)
    :raises ValueError: when the directory holds no offline curve
    :raises MixedDataError: for curves of one task on different data, unless ``allow_mixed_data``
    """
    curves = load_offline_curves(results_dir)
    if curves.empty:
        raise ValueError(f"{results_dir} holds no offline curve (a grid records one with evaluation.offline_every)")
    mixed = mixed_data_versions(curves)
    if not allow_mixed_data:
        check_one_data_version(mixed, str(results_dir))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    analysis = analyse_plateaus(curves)
    rule = (
        f"Plateau: the first evaluated update count from which no later point is significantly higher (95% "
        f"percentile-bootstrap interval over seeds, paired by seed, of the rise reaches 0); plateaued: that point "
        f"lies in the first two thirds of the budget and its success is significantly above zero (else: at the "
        f"floor). Needs at least {MIN_SEEDS} seeds.\n"
    )
    title = f"# Offline learning curves and plateaus: {Path(results_dir).name}\n\n"
    notes = "".join(
        f"\nData: the curves of {task} were trained on {len(found)} versions of the data (SHA-256 of the files): "
        f"{describe_versions(found)}.\n"
        for task, found in mixed.items()
    )
    (out / "plateau.md").write_text(title + plateau_markdown(analysis) + "\n" + rule + notes)
    record = {**analysis, "data versions": mixed} if mixed else analysis
    (out / "plateau.json").write_text(json.dumps(record, indent=1) + "\n")
    plot_offline_curves(curves, analysis, out / "offline_curves.png")
    return analysis
