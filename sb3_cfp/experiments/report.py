"""The report of a results directory: the paper-style table, rliable aggregates, curves and ablation plots.

Every number comes from the runs' ``evaluations.json`` files (only finished runs):

- a run's **offline** score is the success rate of its evaluation at the end of the offline phase, its **online**
  score that of its last evaluation (after ``n_timesteps`` online steps);
- a run's **curve** is its success rate against online env steps, starting at online step 0 with the last
  evaluation before the first online step (after the warm-up for CFP, after the offline phase for O2O);
- a **method** is an algorithm with one setting (``fql_cfp`` or ``qcfql_cfp [warmup_steps=0]``).

Uncertainty is rliable's (``google-research/rliable``, "Deep Reinforcement Learning at the Edge of the
Statistical Precipice", arXiv:2108.13264): percentile 95% confidence intervals from a (stratified) bootstrap
over seeds, with a fixed generator seed, so a report is reproducible:

- per task: the mean over seeds and its bootstrap CI (seeds resampled within each task);
- across tasks: IQM and mean with stratified-bootstrap CIs, performance profiles, and the probability of
  improvement of each CFP variant over its O2O sibling;
- curves: the per-point mean (one task) or IQM (across tasks) with its CI band.

Outputs: ``report.md``, ``per_task.tex``, ``aggregates.tex``, ``report.json`` (every number of the report) and PNGs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_cfp import registry
from sb3_cfp.common.figures import DPI

DEFAULT_REPS = 2000
"""Bootstrap replications (rliable's default is 50000; 2000 keeps a 28-task report to seconds)."""

MIN_SEEDS_FOR_CI = 2
"""Seeds a bootstrap over seeds needs for an interval: every resample of one seed is that seed, so its "CI" is the
value itself ([x, x]), not an estimate of the uncertainty."""


def too_few_seeds_note(cells: dict[str, int]) -> str | None:
    """A warning naming the cells whose brackets are not confidence intervals (fewer than
    :data:`MIN_SEEDS_FOR_CI` seeds), or None when every cell has enough.

    :param cells: a cell's name (``"FQL on task"``) -> its number of seeds
    """
    few = [f"{name} ({n} seed{'s' if n != 1 else ''})" for name, n in cells.items() if n < MIN_SEEDS_FOR_CI]
    if not few:
        return None
    where = "every cell" if len(few) == len(cells) else ", ".join(few)
    return (
        f"Too few seeds for a confidence interval: {where}. A bootstrap over one seed resamples that seed "
        f"only, so its brackets are the value itself, not an uncertainty estimate; run at least {MIN_SEEDS_FOR_CI} "
        "seeds (the paper runs 5)."
    )


DEFAULT_SEED = 0
SEED_FIELDS: tuple[str, ...] = ("offline", "start", "online", "offline_return", "online_return", "gain", "gain_start")
"""Per-seed numbers whose mean and CI the report gives per task and method: the success after the offline phase,
at online step 0, after fine-tuning, the returns, and the paired gains ``online - offline`` and ``online - start``
(each seed's own difference, so the CI of the gain is that of a paired comparison)."""
PROFILE_TAUS = np.linspace(0.0, 1.0, 51)


@dataclasses.dataclass(frozen=True)
class RunRecord:
    """The parts of one finished run's ``evaluations.json`` the report uses.

    :param algo: RL Zoo key
    :param env_id: task
    :param seed: seed
    :param setting_label: ``default`` or the swept values
    :param offline: success rate at the end of the offline phase
    :param start: success rate at online step 0 (after the warm-up for CFP; the offline score for O2O)
    :param online: success rate of the last evaluation
    :param offline_return: mean episode return at the end of the offline phase
    :param online_return: mean episode return of the last evaluation
    :param curve: (online steps, success rate) points, starting at online step 0
    :param compute: the run's ``compute`` record
    :param pretrain_key: its pretraining key
    :param data: size and SHA-256 of each data file it trained on (None: a record written before they were kept)
    :param data_label: what the data were, for figure titles (:func:`data_label`; empty: not read from a record)
    """

    algo: str
    env_id: str
    seed: int
    setting_label: str
    offline: float
    start: float
    online: float
    offline_return: float
    online_return: float
    curve: tuple[tuple[int, float], ...]
    compute: dict[str, Any]
    pretrain_key: str
    data: tuple[tuple[int, str], ...] | None = None
    data_label: str = ""

    @property
    def method(self) -> str:
        """The algorithm, plus the setting unless it is ``default``."""
        return method_name(self.algo, self.setting_label)


def method_name(algo: str, setting_label: str) -> str:
    """``algo`` or ``algo [setting]``.

    :param algo: RL Zoo key
    :param setting_label: the setting label
    """
    return algo if setting_label == "default" else f"{algo} [{setting_label}]"


def display_name(algo: str) -> str:
    """How the paper names a variant: ``FQL-O2O``, ``QCFQL-nstep-CFP``.

    :param algo: RL Zoo key
    """
    variant = registry.entry(algo)
    return f"{variant.title}-{variant.paradigm.upper()}"


def curve_points(evaluations: Sequence[dict[str, Any]]) -> tuple[tuple[int, float], ...]:
    """The curve of a run: per online step, the last evaluation made there (see the module docstring).

    :param evaluations: the run's evaluations, in the order made
    """
    points: dict[int, float] = {}
    for entry in evaluations:
        points[int(entry["online_steps"])] = float(entry["success_rate"])
    return tuple(sorted(points.items()))


def data_label(files: Sequence[str], dataset_dir: str | None, demos: dict[str, Any] | None) -> str:
    """What a run's data were, in a few words: the second line of its figure titles.

    :param files: the data files the run recorded (empty: not recorded)
    :param dataset_dir: the ``dataset_kwargs["dataset_dir"]`` of its config (None: the loader's default)
    :param demos: the ``demos.json`` beside its data files (None: none found), which marks task-directed
        demonstrations (:data:`~sb3_cfp.datasets.provenance.DEMOS_FILE`)
    """
    if demos is not None:
        return f"{demos['train_episodes']} task-directed demos (synthetic)"
    folders = sorted({str(Path(f).parent) for f in files})
    if folders:
        return "data: " + ", ".join(folders)
    if dataset_dir is not None:
        return f"data: {dataset_dir}"
    return "data: the loader's default files for the id"


def _run_data_label(record: dict[str, Any], config_path: Path) -> str:
    """:func:`data_label` of a run record, with its config and any ``demos.json`` found beside its data."""
    from sb3_cfp.datasets.provenance import DEMOS_FILE

    files = [str(f["path"]) for f in record.get("data") or []]
    dataset_dir = None
    if config_path.is_file():
        kwargs = json.loads(config_path.read_text()).get("config", {}).get("kwargs", {})
        dataset_dir = (kwargs.get("dataset_kwargs") or {}).get("dataset_dir")
    candidates = [Path(f).parent / DEMOS_FILE for f in files]
    if dataset_dir is not None:
        candidates.append(Path(dataset_dir) / DEMOS_FILE)
    found = next((c for c in candidates if c.is_file()), None)
    return data_label(files, dataset_dir, None if found is None else json.loads(found.read_text()))


def read_run(path: str | Path) -> RunRecord:
    """Read one ``evaluations.json``.

    :param path: the file
    :raises ValueError: if the run is not finished or has no offline evaluation
    """
    data = json.loads(Path(path).read_text())
    if data.get("status") != "done":
        raise ValueError(f"{path}: the run is not finished (status {data.get('status')!r})")
    evaluations = data["evaluations"]
    offline = [e for e in evaluations if e["phase"] == "offline"]
    if not offline:
        raise ValueError(f"{path}: no evaluation at the end of the offline phase")
    curve = curve_points(evaluations)
    return RunRecord(
        algo=data["algo"],
        env_id=data["env_id"],
        seed=int(data["seed"]),
        setting_label=data["setting_label"],
        offline=float(offline[-1]["success_rate"]),
        start=float(curve[0][1]),
        online=float(evaluations[-1]["success_rate"]),
        offline_return=float(offline[-1]["return_mean"]),
        online_return=float(evaluations[-1]["return_mean"]),
        curve=curve,
        compute=data.get("compute", {}),
        pretrain_key=data.get("pretrain_key", ""),
        data=None if data.get("data") is None else tuple((int(f["bytes"]), str(f["sha256"])) for f in data["data"]),
        data_label=_run_data_label(data, Path(path).parent / "config.json"),
    )


@dataclasses.dataclass
class Results:
    """The finished runs of a results directory, and what is missing.

    :param name: the grid's name
    :param runs: finished runs
    :param missing: run ids of the grid without a finished record, with the reason
    """

    name: str
    runs: list[RunRecord]
    missing: dict[str, str]

    def methods(self) -> list[str]:
        """Methods in a stable order: family order of the registry, O2O before CFP, then setting."""
        order = {key: i for i, key in enumerate(_table_order())}
        pairs = sorted({(r.algo, r.setting_label) for r in self.runs}, key=lambda p: (order[p[0]], p[1]))
        return [method_name(a, s) for a, s in pairs]

    def tasks(self) -> list[str]:
        """Tasks in grid order."""
        seen: dict[str, None] = {}
        for run in self.runs:
            seen.setdefault(run.env_id, None)
        return list(seen)

    def select(self, method: str, task: str) -> list[RunRecord]:
        """The runs of one method on one task, by seed.

        :param method: a method name
        :param task: an env id
        """
        return sorted((r for r in self.runs if r.method == method and r.env_id == task), key=lambda r: r.seed)


def _table_order() -> list[str]:
    """Algorithm keys in the paper's table order: QC, FQL, QCFQL-nstep, QCFQL; O2O then CFP."""
    families = ("qc", "fql", "qcfql_nstep", "qcfql")
    return [registry.sibling(f, p).key for f in families for p in registry.PARADIGMS]


def load_results(results_dir: str | Path) -> Results:
    """Read every finished run of a results directory.

    :param results_dir: a directory written by :func:`sb3_cfp.experiments.run_grid`
    :raises FileNotFoundError: if it holds no ``grid.json``
    """
    root = Path(results_dir)
    manifest_path = root / "grid.json"
    if not manifest_path.is_file():
        raise FileNotFoundError(f"{str(root)!r} is not a results directory (no grid.json)")
    manifest = json.loads(manifest_path.read_text())
    runs, missing = [], {}
    for entry in manifest["runs"]:
        folder = root / "runs" / entry["run_id"]
        path = folder / "evaluations.json"
        status_path = folder / "status.json"
        status = json.loads(status_path.read_text()) if status_path.is_file() else {}
        if status.get("status") != "done" or status.get("config_hash") != entry["config_hash"]:
            missing[entry["run_id"]] = status.get("error") or status.get("status", "not started")
            continue
        try:
            runs.append(read_run(path))
        except (OSError, ValueError, KeyError) as exc:  # a damaged record is reported, not fatal
            missing[entry["run_id"]] = f"unreadable evaluations.json: {type(exc).__name__}: {exc}"
    return Results(manifest.get("name", root.name), runs, missing)


class MixedDataError(ValueError):
    """Runs of one task trained on different data files (or some of them on unrecorded ones)."""


def refuse_mixed_data(results: Results) -> None:
    """Refuse a report that would set runs trained on different data side by side.

    Within each task, every run must name the same data files by content (size and SHA-256). Records written before
    runs kept this (no ``data`` field) pass when all runs of the task lack it, as the committed older records do.

    :param results: the finished runs
    :raises MixedDataError: naming the task and the runs of each data version
    """
    problems = []
    for task in results.tasks():
        versions: dict[Any, list[str]] = {}
        for run in results.runs:
            if run.env_id == task:
                versions.setdefault(run.data, []).append(f"{run.method} seed {run.seed}")
        if len(versions) > 1:
            described = "; ".join(
                f"{'unrecorded data' if data is None else 'data ' + ', '.join(h[:12] for _, h in data)}: "
                f"{', '.join(runs[:4])}{' ...' if len(runs) > 4 else ''} ({len(runs)} runs)"
                for data, runs in versions.items()
            )
            problems.append(f"{task}: {len(versions)} versions of the data ({described})")
    if problems:
        raise MixedDataError(
            f"{results.name!r}: runs trained on different data would be reported together: {' | '.join(problems)}. "
            "Rerun them on one version, or pass --allow-mixed-data (allow_mixed_data=True) to report them anyway"
        )


# -------------------------------------------------------------------------------------------------- statistics
def _random_state(seed: int) -> np.random.RandomState:
    return np.random.RandomState(seed)


@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """Seed numpy's global generator for one rliable call, then restore it.

    rliable's stratified bootstrap draws its resampling indices from ``np.random`` whatever ``random_state`` it is
    given (``StratifiedBootstrap.update_indices``), so the global generator is what makes a CI reproducible.
    """
    from sb3_cfp.common.checkpoints import isolated_rng

    with isolated_rng(seed), warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # arch's notice about the random_state rliable passes it
        yield


def interval(
    scores: np.ndarray, func: Callable[[np.ndarray], np.ndarray], reps: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """rliable's point estimate and percentile 95% CI of ``func`` over a (runs x tasks [x points]) matrix.

    :param scores: the scores
    :param func: aggregate returning a 1-D array
    :param reps: bootstrap replications
    :param seed: generator seed
    :return: point (k,), CI (2, k)
    """
    from rliable import library as rly

    with _seeded(seed):
        point, ci = rly.get_interval_estimates(
            {"m": scores}, func, reps=reps, random_state=_random_state(seed), method="percentile"
        )
    return np.asarray(point["m"], dtype=float), np.asarray(ci["m"], dtype=float)


def difference_interval(a: np.ndarray, b: np.ndarray, reps: int, seed: int) -> tuple[float, list[float]]:
    """Difference of means ``mean(a) - mean(b)`` of two independent groups of seeds, with a percentile 95% CI from
    resampling each group's seeds with replacement (the runs of two methods share no offline phase, so they are not
    paired).

    :param a: (n_a,) scores of one method
    :param b: (n_b,) scores of the other
    :param reps: bootstrap replications
    :param seed: generator seed
    """
    rng = _random_state(seed)
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    boot_a = a[rng.randint(0, len(a), size=(reps, len(a)))].mean(axis=1)
    boot_b = b[rng.randint(0, len(b), size=(reps, len(b)))].mean(axis=1)
    low, high = np.percentile(boot_a - boot_b, [2.5, 97.5])
    return float(a.mean() - b.mean()), [float(low), float(high)]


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


def _aggregate_func(x: np.ndarray) -> np.ndarray:
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])


def _per_point(aggregate: Callable[[np.ndarray], float]) -> Callable[[np.ndarray], np.ndarray]:
    return lambda x: np.array([aggregate(x[..., i]) for i in range(x.shape[-1])])


# -------------------------------------------------------------------------------------------------- analysis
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
                point, ci = interval(score_matrix(results, method, kept, field), _aggregate_func, reps, seed)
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
            point, ci = interval(cube, _per_point(metrics.aggregate_iqm), reps, seed)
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
        "too_few_seeds": too_few_seeds_note(
            {
                f"{_method_header(m)} on {task}": len(cells[m]["seeds"])
                for task, cells in per_task.items()
                for m in cells
            }
        ),
        "compute": _compute(results, methods),
        "missing_runs": results.missing,
    }


def _profiles(results: Results, methods: Sequence[str], tasks: Sequence[str], reps: int, seed: int) -> dict:
    from rliable import library as rly

    scores = {m: score_matrix(results, m, tasks, "online") for m in methods}
    with _seeded(seed):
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
        with _seeded(seed):
            point, ci = rly.get_interval_estimates(
                {"p": (x, y)}, metrics.probability_of_improvement, reps=reps, random_state=_random_state(seed)
            )
        out[f"{cfp} > {o2o}"] = {"point": float(point["p"]), "ci": [float(ci["p"][0]), float(ci["p"][1])]}
    return out


def _compute(results: Results, methods: Sequence[str]) -> dict[str, Any]:
    """Wall time and updates per method and per paradigm; a shared offline phase counts once in each total.

    Offline phases copied in from another grid (``run --pretrained-from``) are totalled apart, under
    ``imported_offline_*``: that time was spent, and is reported, in the other grid.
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
                out[f"{prefix}offline_wall_s"] += offline.get("wall_s", 0.0)
                out[f"{prefix}offline_updates"] += offline.get("updates", 0)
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


# -------------------------------------------------------------------------------------------------- tables
def _pct(value: float) -> str:
    return f"{100 * value:.1f}"


OFFLINE_ONLY_STEPS = 1
"""A method whose runs end at this many online steps or fewer had no online phase worth the name (a control grid
that spends its updates offline: a run needs one online step); its fine-tuning columns are left empty."""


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
        fmt = lambda s: f"{_pct(s['mean'])}\\,{{\\scriptsize[{_pct(s['ci'][0])}, {_pct(s['ci'][1])}]}}"  # noqa: E731
        return f"{fmt(off)} $\\rightarrow$ {fmt(on)}" if online else f"{fmt(off)} (offline only)"
    fmt = lambda s: f"{_pct(s['mean'])} [{_pct(s['ci'][0])}, {_pct(s['ci'][1])}]"  # noqa: E731
    return f"{fmt(off)} → {fmt(on)}" if online else f"{fmt(off)} (offline only)"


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


def per_task_table(report: dict[str, Any], latex: bool = False) -> str:
    """The paper-style table: one row per task, one column per method, ``offline → online`` success (%).

    A CFP cell is marked ▲ (LaTeX: bold) when its final-success CI lies above its O2O sibling's and ▼ (italic)
    when below.

    :param report: the result of :func:`analyse`
    :param latex: LaTeX instead of markdown
    """
    methods = report["methods"]
    pairs = dict(cfp_pairs(methods))
    header = ["Task", *[_method_header(m) for m in methods]]
    rows = []
    for task in report["tasks"]:
        cells = [task]
        for method in methods:
            entry = report["per_task"][task].get(method)
            if entry is None:
                cells.append("--")
                continue
            online = has_online_phase(report, task, method)
            text = _cell(entry, latex, online)
            mark = ""
            if online and method in pairs and pairs[method] in report["per_task"][task]:
                mark = significance(entry, report["per_task"][task][pairs[method]])
            if latex:
                text = f"\\textbf{{{text}}}" if mark == "better" else f"\\textit{{{text}}}" if mark == "worse" else text
            else:
                text += " ▲" if mark == "better" else " ▼" if mark == "worse" else ""
            cells.append(text)
        rows.append(cells)
    if latex:
        lines = [
            "\\begin{tabular}{l" + "c" * len(methods) + "}",
            "\\toprule",
            " & ".join(_latex_escape(h) for h in header) + " \\\\",
            "\\midrule",
            *[" & ".join([_latex_escape(r[0]), *r[1:]]) + " \\\\" for r in rows],
            "\\bottomrule",
            "\\end{tabular}",
        ]
        return "\n".join(lines) + "\n"
    return _markdown(header, rows)


def phase_table(report: dict[str, Any]) -> str:
    """Per task and method: success (%) after the offline phase, after the warm-up (CFP), after fine-tuning, the
    paired gain of fine-tuning, and the difference to the O2O sibling; means over seeds with 95% CIs (markdown).

    A gain or difference is marked ``*`` when its CI excludes zero. A method without an online phase
    (:func:`has_online_phase`) gets ``–`` in the three fine-tuning columns.

    :param report: the result of :func:`analyse`
    """

    def fmt(entry: dict[str, Any], signed: bool = False) -> str:
        mean, (low, high) = entry["mean"], entry["ci"]
        text = (
            f"{100 * mean:+.1f} [{100 * low:+.1f}, {100 * high:+.1f}]"
            if signed
            else (f"{_pct(mean)} [{_pct(low)}, {_pct(high)}]")
        )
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
                    _method_header(method),
                    str(len(entry["seeds"])),
                    fmt(entry["offline"]),
                    fmt(entry["start"]) if cfp else "–",
                    fmt(entry["online"]) if online else "– (no online phase)",
                    fmt(entry["gain"], signed=True) if online else "–",
                    fmt(difference["online"], signed=True) if difference and online else "–",
                ]
            )
    return _markdown(header, rows)


def return_table(report: dict[str, Any]) -> str:
    """Mean episode return ``offline → online`` per task and method, with 95% CIs (markdown).

    :param report: the result of :func:`analyse`
    """
    methods = report["methods"]
    rows = []
    for task in report["tasks"]:
        cells = [task]
        for method in methods:
            entry = report["per_task"][task].get(method)
            if entry is None:
                cells.append("--")
                continue
            fmt = lambda s: f"{s['mean']:.1f} [{s['ci'][0]:.1f}, {s['ci'][1]:.1f}]"  # noqa: E731
            cells.append(f"{fmt(entry['offline_return'])} → {fmt(entry['online_return'])}")
        rows.append(cells)
    return _markdown(["Task", *[_method_header(m) for m in methods]], rows)


def aggregates_table(report: dict[str, Any], latex: bool = False) -> str:
    """IQM and mean (%) with 95% CIs per method, after the offline phase and after online fine-tuning.

    :param report: the result of :func:`analyse`
    :param latex: LaTeX instead of markdown
    """
    header = ["Method", "IQM offline", "IQM online", "Mean offline", "Mean online"]
    rows = []
    for method, entry in report["aggregates"].items():
        cells = [_method_header(method)]
        for metric in ("iqm", "mean"):
            for field in ("offline", "online"):
                value = entry[field][metric]
                cells.append(f"{_pct(value['point'])} [{_pct(value['ci'][0])}, {_pct(value['ci'][1])}]")
        rows.append(cells)  # IQM offline, IQM online, mean offline, mean online: the header order
    if latex:
        lines = [
            "\\begin{tabular}{lcccc}",
            "\\toprule",
            " & ".join(header) + " \\\\",
            "\\midrule",
            *[" & ".join([_latex_escape(r[0]), *r[1:]]) + " \\\\" for r in rows],
            "\\bottomrule",
            "\\end{tabular}",
        ]
        return "\n".join(lines) + "\n"
    return _markdown(header, rows)


def _method_header(method: str) -> str:
    algo, _, rest = method.partition(" ")
    return f"{display_name(algo)} {rest}".strip()


def _latex_escape(text: str) -> str:
    return text.replace("_", "\\_").replace("&", "\\&").replace("%", "\\%")


def _markdown(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


# -------------------------------------------------------------------------------------------------- plots
def _pyplot() -> Any:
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


def plot_curves(report: dict[str, Any], path: Path, dpi: int = DPI) -> None:
    """Success vs online steps per task (mean over seeds, 95% CI band), one panel per task, titled with the task
    and what its data were (:func:`data_label`).

    :param report: the result of :func:`analyse`
    :param path: the PNG file
    :param dpi: resolution
    """
    from rliable import plot_utils

    plt = _pyplot()
    tasks = report["tasks"]
    cols = min(4, len(tasks))
    rows = math.ceil(len(tasks) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(max(4.2 * cols, 7.0), 3.2 * rows + 0.6), squeeze=False)
    for ax, task in zip(axes.flat, tasks):
        methods = list(report["curves"][task])
        for method in methods:
            c = report["curves"][task][method]
            plot_utils.plot_sample_efficiency_curve(
                np.asarray(c["steps"]),
                {method: np.asarray(c["mean"])},
                {method: np.asarray([c["ci_low"], c["ci_high"]])},
                algorithms=[method],
                colors=_colors(report["methods"]),
                ax=ax,
                xlabel="online env steps",
                ylabel="success rate",
                labelsize="medium",
                ticklabelsize="medium",
            )
        ax.set_title(f"{task}\n{report['data_labels'][task]}", fontsize="medium")
        ax.set_ylim(-0.02, 1.02)
    for ax in list(axes.flat)[len(tasks) :]:
        ax.axis("off")
    legend_rows = _legend(fig, report["methods"], columns=2 if cols == 1 else 4)
    fig.tight_layout(rect=(0, 0, 1, 1 - (0.07 * legend_rows + 0.02) * 3.8 / (3.2 * rows + 0.6)))
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_aggregate_curves(report: dict[str, Any], path: Path, methods: Sequence[str] | None = None, dpi: int = DPI):
    """IQM success across tasks vs online steps, with stratified-bootstrap 95% CI bands.

    :param report: the result of :func:`analyse`
    :param path: the PNG file
    :param methods: which methods (default: all)
    :param dpi: resolution
    """
    from rliable import plot_utils

    plt = _pyplot()
    methods = list(methods or report["aggregate_curves"])
    fig, ax = plt.subplots(figsize=(6, 4))
    for method in methods:
        c = report["aggregate_curves"][method]
        plot_utils.plot_sample_efficiency_curve(
            np.asarray(c["steps"]),
            {method: np.asarray(c["iqm"])},
            {method: np.asarray([c["ci_low"], c["ci_high"]])},
            algorithms=[method],
            colors=_colors(report["methods"]),
            ax=ax,
            xlabel="online env steps",
            ylabel=f"IQM success ({len(report['aggregate_tasks'])} tasks)",
            labelsize="medium",
            ticklabelsize="medium",
        )
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(shared_data_label(report), fontsize="medium")
    _axis_legend(ax, methods, _colors(report["methods"]), [_method_header(m) for m in methods])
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

    plt = _pyplot()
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
    _axis_legend(ax, methods, _colors(report["methods"]), [_method_header(m) for m in methods])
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
    from rliable import plot_utils

    plt = _pyplot()
    methods = [m for m in report["aggregate_curves"] if m.partition(" ")[0] == algo]
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8))
    colors = _colors(methods)
    for method in methods:
        c = report["aggregate_curves"][method]
        plot_utils.plot_sample_efficiency_curve(
            np.asarray(c["steps"]),
            {method: np.asarray(c["iqm"])},
            {method: np.asarray([c["ci_low"], c["ci_high"]])},
            algorithms=[method],
            colors=colors,
            ax=left,
            xlabel="online env steps",
            ylabel="IQM success",
            labelsize="medium",
            ticklabelsize="medium",
        )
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
    fig.legend(handles, [_method_header(m) for m in methods], loc="upper center", ncol=ncol, fontsize="medium")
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


# -------------------------------------------------------------------------------------------------- writing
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
    return field


def paired_interval(a: np.ndarray, b: np.ndarray, reps: int, seed: int) -> tuple[float, list[float]]:
    """Mean of the per-seed differences ``a - b`` with a percentile 95% CI from resampling the seeds.

    :param a: (n,) scores, one per seed
    :param b: (n,) scores of the same seeds
    :param reps: bootstrap replications
    :param seed: generator seed
    """
    entry = _mean_interval(np.asarray(a, dtype=float) - np.asarray(b, dtype=float), reps, seed)
    return entry["mean"], entry["ci"]


def _mean_interval(x: np.ndarray, reps: int, seed: int) -> dict[str, Any]:
    """Mean of ``x`` with a percentile 95% CI from resampling its entries with replacement."""
    x = np.asarray(x, dtype=float)
    boot = x[_random_state(seed).randint(0, len(x), size=(reps, len(x)))].mean(axis=1)
    return {"mean": float(x.mean()), "ci": [float(v) for v in np.percentile(boot, [2.5, 97.5])]}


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
        for task in a.tasks():
            runs_b = {r.seed: r for r in b.select(method, task)}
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
                    "a_mean": _mean_interval(va, reps, seed),
                    "b_mean": _mean_interval(vb, reps, seed),
                    "difference": {"mean": diff, "ci": ci},
                    "a_higher": int((va > vb).sum()),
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


def compare_too_few_seeds(comparison: dict[str, Any]) -> str | None:
    """:func:`too_few_seeds_note` for the rows of :func:`compare_results`.

    :param comparison: its return value
    """
    rows = comparison["rows"]
    return too_few_seeds_note({f"{_method_header(r['method'])} on {r['task']}": len(r["seeds"]) for r in rows})


def compare_table(comparison: dict[str, Any]) -> str:
    """The comparison of :func:`compare_results` as a markdown table (success rates in percent).

    :param comparison: its return value
    """
    a, b = comparison["a"], comparison["b"]
    percent = all(f in ("offline", "start", "online") or f.startswith("online@") for f in (a["field"], b["field"]))
    fmt = _pct if percent else (lambda v: f"{v:.1f}")
    cell = lambda e: f"{fmt(e['mean'])} [{fmt(e['ci'][0])}, {fmt(e['ci'][1])}]"  # noqa: E731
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
            _method_header(r["method"]),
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
    return title + _markdown(header, rows) + note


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
                "| Comparison | P(X > Y) [95% CI] |",
                "|---|---|",
            ]
            for name, value in report["probability_of_improvement"].items():
                x, _, y = name.partition(" > ")
                lines.append(
                    f"| {_method_header(x)} > {_method_header(y)} | {value['point']:.2f} "
                    f"[{value['ci'][0]:.2f}, {value['ci'][1]:.2f}] |"
                )
            lines.append("")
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
    rows = [row(_method_header(m), c) for m, c in compute["methods"].items()]
    rows += [row(f"all {p.upper()} runs", c) for p, c in compute["paradigms"].items()]
    lines += [_markdown(header, rows)]
    imported = [(m, c) for m, c in compute["methods"].items() if c.get("imported_offline_phases")]
    if imported:
        lines += [
            "Offline phases copied from another grid (`run --pretrained-from`) are not in the table (neither their "
            "count nor their time): they were computed, and are reported, there.",
            "",
            *(
                f"- {_method_header(m)}: {c['imported_offline_phases']} offline phase(s) from "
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
