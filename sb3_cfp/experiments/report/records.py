"""The records a report reads: one finished run's ``evaluations.json`` (:class:`RunRecord`), the finished runs of a
results directory (:class:`Results`), how methods are named, and the check that runs of one task trained on the same
data (:func:`refuse_mixed_data`)."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_cfp import registry

OFFLINE_ONLY_STEPS = 1
"""A method whose runs end at this many online steps or fewer had no online phase worth the name (a control grid
that spends its updates offline: a run needs one online step); its fine-tuning columns are left empty."""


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
    :param episodes: episodes per evaluation (the fewest of the run's evaluations; 0: a record that does not say)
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
    episodes: int = 0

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


def method_header(method: str) -> str:
    """How a table or legend names a method: the paper's name, then the setting (``QCFQL-CFP [warmup_steps=0]``).

    :param method: a method name (:func:`method_name`)
    """
    algo, _, rest = method.partition(" ")
    return f"{display_name(algo)} {rest}".strip()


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
    :param demos: the ``demos.json`` of its data as the run recorded it (None: not recorded), which marks
        task-directed demonstrations (:data:`~sb3_cfp.datasets.provenance.DEMOS_FILE`)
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
    """:func:`data_label` of a run record, from the record and its config alone (never from files on this machine,
    so that a report rebuilt elsewhere from the same records is the same)."""
    files = [str(f["path"]) for f in record.get("data") or []]
    dataset_dir = None
    if config_path.is_file():
        kwargs = json.loads(config_path.read_text()).get("config", {}).get("kwargs", {})
        dataset_dir = (kwargs.get("dataset_kwargs") or {}).get("dataset_dir")
    return data_label(files, dataset_dir, record.get("demos"))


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
        episodes=min(int(e.get("episodes", 0)) for e in evaluations),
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
