"""The results directory of a grid: where each file lives, and the rules that keep its contents safe.

::

    RESULTS_DIR/
      grid.yml                     the grid as given (written once)
      grid.json                    the expanded grid: name, grid hash, every run's id, config hash, pretraining key
      progress.json                the grid's progress (updated while it runs)
      pretrained/<key>/            one shared offline phase (see docs/experiments.md)
        model.zip, rng.pt          the model at the end of its offline phase, and the generator states then
        pretrain.json              its config, status, wall time, updates, attempts
        progress*.csv              the offline phase's logs (one file per attempt)
        checkpoints/               while it runs
      runs/<algo>/<env_id>/<setting>/seed<k>/
        config.json                the run's full config, its hash and pretraining key
        status.json                running / done / failed, with every attempt (start, end, error, traceback)
        evaluations.json           the evaluation record (:mod:`sb3_cfp.experiments.records`)
        progress*.csv              the run's logs (warm-up and online; one file per attempt)
        model.zip                  the final model
        checkpoints/               the newest checkpoint while it runs

Rules: a results directory belongs to one grid (:func:`claim`): another grid is refused. A file that records a
finished result is never rewritten; every JSON file is written atomically.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import time
import traceback
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import yaml
from filelock import FileLock, Timeout

from sb3_cfp.common.atomic import write_json
from sb3_cfp.experiments.grid import Grid, GridError, RunConfig

RESULTS_FORMAT = "sb3_cfp.experiments/results/1"


class ResultsDirError(GridError):
    """A results directory that cannot take this grid."""


def run_dir(root: str | Path, run: RunConfig) -> Path:
    """``runs/<algo>/<env_id>/<setting>/seed<k>`` under ``root``.

    :param root: the results directory
    :param run: the run
    """
    return Path(root) / "runs" / run.run_id


def pretrain_dir(root: str | Path, key: str) -> Path:
    """``pretrained/<key>`` under ``root``.

    :param root: the results directory
    :param key: a pretraining key
    """
    return Path(root) / "pretrained" / key


def read_json(path: str | Path) -> Any:
    """Parse a JSON file.

    :param path: the file
    """
    return json.loads(Path(path).read_text())


def grid_manifest(grid: Grid) -> dict[str, Any]:
    """The content of ``grid.json``.

    :param grid: the grid
    """
    return {
        "format": RESULTS_FORMAT,
        "name": grid.name,
        "grid_hash": grid.grid_hash,
        "reuse_pretrained": grid.reuse_pretrained,
        "runs": [{"run_id": r.run_id, "config_hash": r.config_hash, "pretrain_key": r.pretrain_key} for r in grid.runs],
    }


def claim(root: str | Path, grid: Grid) -> Path:
    """Make ``root`` the results directory of ``grid``, or check that it already is.

    :param root: the results directory (created if needed)
    :param grid: the grid
    :raises ResultsDirError: when ``root`` holds another grid's results, or files that are not a grid's results
    """
    folder = Path(root)
    manifest_path = folder / "grid.json"
    if folder.exists() and not folder.is_dir():
        raise ResultsDirError(f"results path {str(folder)!r} exists and is not a directory")
    if manifest_path.is_file():
        existing = read_json(manifest_path)
        if existing.get("grid_hash") != grid.grid_hash:
            mine = {r.run_id: r.config_hash for r in grid.runs}
            theirs = {r["run_id"]: r["config_hash"] for r in existing.get("runs", [])}
            only_new = sorted(set(mine) - set(theirs))
            only_old = sorted(set(theirs) - set(mine))
            changed = sorted(k for k in set(mine) & set(theirs) if mine[k] != theirs[k])
            detail = "; ".join(
                part
                for part in (
                    f"{len(only_new)} runs not in it (e.g. {only_new[0]})" if only_new else "",
                    f"{len(only_old)} of its runs not in this grid (e.g. {only_old[0]})" if only_old else "",
                    f"{len(changed)} runs with a different config (e.g. {changed[0]})" if changed else "",
                    "a different reuse_pretrained" if existing.get("reuse_pretrained") != grid.reuse_pretrained else "",
                )
                if part
            )
            raise ResultsDirError(
                f"results directory {str(folder)!r} holds the results of another grid "
                f"({existing.get('name')!r}, hash {str(existing.get('grid_hash'))[:12]}): {detail}. "
                "Nothing was changed; use another --out directory"
            )
        return folder
    if folder.is_dir() and any(folder.iterdir()):
        raise ResultsDirError(
            f"results directory {str(folder)!r} is not empty and holds no grid.json: refusing to write into it"
        )
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "grid.yml").write_text(yaml.safe_dump(grid.spec, sort_keys=False))
    write_json(manifest_path, grid_manifest(grid))
    return folder


def _without_offline_steps(pretrain_config: dict[str, Any]) -> tuple[dict[str, Any], Any]:
    kwargs = dict(pretrain_config.get("kwargs", {}))
    steps = kwargs.pop("offline_steps", None)
    return {**pretrain_config, "kwargs": kwargs}, steps


def _finished_phases(pretrained_root: str | Path) -> Iterator[tuple[Path, dict[str, Any]]]:
    """The finished offline phases under a ``pretrained/`` folder, in name order, with their pretraining configs."""
    root = Path(pretrained_root)
    if not root.is_dir():
        return
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        if has_pretrained_model(folder, folder.name):
            yield folder, read_json(folder / "pretrain.json").get("pretrain_config", {})


def shorter_pretraining(pretrained_root: str | Path, config: RunConfig) -> Path | None:
    """The finished offline phase that ``config``'s offline phase continues, if there is one: the ``pretrained/<key>``
    folder under ``pretrained_root`` whose pretraining config equals ``config``'s but for fewer ``offline_steps``
    (the longest such phase). Its model, saved at the end of its phase with the random state, continues as the longer
    phase would (:meth:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm.extend_offline`), so an equal-updates control
    starts from the study's pretrained model instead of repeating its offline updates.

    :param pretrained_root: a results directory's ``pretrained/`` folder
    :param config: a run of the pretraining to compute (its grid sets ``offline_steps``)
    """
    mine, steps = _without_offline_steps(config.pretrain_config())
    if not isinstance(steps, int):
        return None
    best: tuple[int, Path] | None = None
    for folder, their_config in _finished_phases(pretrained_root):
        theirs, their_steps = _without_offline_steps(their_config)
        if theirs == mine and isinstance(their_steps, int) and their_steps < steps:
            if best is None or their_steps > best[0]:
                best = (their_steps, folder)
    return None if best is None else best[1]


def same_offline_phase(theirs: dict[str, Any], mine: dict[str, Any]) -> bool:
    """Whether the offline phase of pretraining config ``theirs`` is that of ``mine`` (both
    :meth:`~sb3_cfp.experiments.grid.RunConfig.pretrain_config`): equal but for the names of the online-only
    settings, of which ``theirs`` names no more than ``mine`` (see :func:`equivalent_pretraining`).

    :param theirs: the finished phase's config
    :param mine: the config of the phase to compute
    """
    theirs, mine = dict(theirs), dict(mine)
    their_names, my_names = set(theirs.pop("online_keys", [])), set(mine.pop("online_keys", []))
    return theirs == mine and their_names <= my_names


def equivalent_pretraining(pretrained_root: str | Path, config: RunConfig) -> Path | None:
    """A finished offline phase under ``pretrained_root`` that is ``config``'s under another key: its pretraining
    config equals ``config``'s but for the names of the online-only settings
    (:data:`~sb3_cfp.experiments.grid.ONLINE_ONLY_KEYS`), of which
    its grid named no more than ``config``'s does. The key keeps those names because runs sharing one checkpoint set
    the same attributes on it; a run sets every online-only setting it names on the model it loads, so a phase whose
    grid left one of them at its default (``warmup_q_loss`` in a probe, named by a Q-loss ablation) is the same phase.

    :param pretrained_root: a results directory's ``pretrained/`` folder
    :param config: a run of the pretraining to compute
    """
    mine = config.pretrain_config()
    return next(
        (
            folder
            for folder, theirs in _finished_phases(pretrained_root)
            if folder.name != config.pretrain_key and same_offline_phase(theirs, mine)
        ),
        None,
    )


IMPORTED_FILE = "imported.json"
"""Written into a pretrained folder copied from another grid: ``{"from_grid": <that grid's name>}``."""


def import_pretrained(root: str | Path, grid: Grid, source: str | Path) -> list[str]:
    """Copy into ``root`` the finished pretrained models of another results directory that this grid can use.

    A pretraining key names its offline settings exactly (:meth:`RunConfig.pretrain_key`), so a finished
    ``source/pretrained/<key>`` with one of this grid's keys is the offline phase those runs would train; copying it
    (not linking: each results directory stays self-contained) lets them start from it. For a key the source lacks,
    the source's same phase under a key that names fewer online-only settings (:func:`equivalent_pretraining`) is
    copied under this grid's key (the source's ``pretrain.json`` kept as ``pretrain.source.json``, its key in
    ``imported.json``), else its longest shorter offline phase of the same settings (:func:`shorter_pretraining`) is
    copied, and this grid's pretraining continues it. Keys this grid already has
    are left alone; unfinished source folders are not copied. Each copy gets an ``imported.json`` naming the source
    grid, which the runs starting from it carry into their compute record (``compute.offline.from_grid``).

    :param root: this grid's results directory (claimed)
    :param grid: the grid
    :param source: the other results directory
    :return: the keys copied
    :raises ResultsDirError: if ``source`` is not a results directory, or holds none of this grid's keys
    """
    source = Path(source)
    if not (source / "grid.json").is_file():
        raise ResultsDirError(f"--pretrained-from {str(source)!r} is not a results directory (no grid.json there)")
    groups = grid.pretrain_groups()
    pretrained = Path(source) / "pretrained"
    # key it takes here -> source folder: the same key; else the same phase under a key naming fewer online-only
    # settings; else a shorter offline phase of the same settings, kept under its key and continued here (the
    # equal-updates control)
    usable: dict[str, Path] = {}
    for key, runs in groups.items():
        if has_pretrained_model(pretrain_dir(source, key), key):
            usable[key] = pretrain_dir(source, key)
        elif (same := equivalent_pretraining(pretrained, runs[0])) is not None:
            usable[key] = same
        elif (shorter := shorter_pretraining(pretrained, runs[0])) is not None:
            usable.setdefault(shorter.name, shorter)
    if not usable:
        raise ResultsDirError(
            f"--pretrained-from {str(source)!r} holds no finished pretrained model with one of this grid's "
            f"{len(groups)} pretraining keys, nor a shorter offline phase of one: its offline settings differ "
            "(python -m sb3_cfp.experiments show lists the keys)"
        )
    origin = {"from_grid": str(read_json(source / "grid.json").get("name", source.name))}
    copied = []
    for key, folder in usable.items():
        target = pretrain_dir(root, key)
        if target.exists():
            continue
        tmp = target.with_name(f".{key}.tmp-{os.getpid()}")
        shutil.copytree(folder, tmp, ignore=shutil.ignore_patterns("checkpoints", ".*"))
        # the runs record where their offline phase was computed, so a report does not count its time twice
        imported = dict(origin)
        if folder.name != key:  # the same phase under this grid's key; the source's record is kept beside it
            os.replace(tmp / "pretrain.json", tmp / "pretrain.source.json")
            record = read_json(tmp / "pretrain.source.json")
            record.update(config_hash=key, pretrain_key=key, pretrain_config=groups[key][0].pretrain_config())
            write_json(tmp / "pretrain.json", record)
            imported["from_key"] = folder.name
        write_json(tmp / IMPORTED_FILE, imported)
        os.replace(tmp, target)
        copied.append(key)
    return copied


DRIVER_FILE = "driver.json"
"""Who holds a results directory's lock: pid, host and start time of the driver (informative; the lock decides)."""


@contextlib.contextmanager
def driver_lock(root: str | Path) -> Iterator[None]:
    """Hold the results directory's lock while a grid runs: one driver per directory, a second one is refused.

    The lock is an OS file lock (:class:`filelock.FileLock` on ``.lock``), so it is released however its driver
    ends, SIGKILL included; the next driver then continues the unfinished runs from their checkpoints.

    :param root: the results directory
    :raises ResultsDirError: when another driver holds it, naming that driver
    """
    lock = FileLock(str(Path(root) / ".lock"))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        holder = Path(root) / DRIVER_FILE
        try:
            info = read_json(holder)
            who = f"pid {info['pid']} on {info['host']}, started {time.ctime(info['started'])}"
        except (OSError, ValueError, KeyError, TypeError):
            who = "a driver that has not recorded itself yet"
        raise ResultsDirError(
            f"another driver is running a grid in {str(root)!r} ({who}): two drivers on one results directory are "
            "refused. Wait for it to finish, or stop it (its unfinished runs continue from their checkpoints on "
            "the next run)"
        ) from None
    try:
        write_json(Path(root) / DRIVER_FILE, {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()})
        yield
    finally:
        lock.release()


# ---------------------------------------------------------------------------------------------- status records
def read_status(folder: str | Path) -> dict[str, Any] | None:
    """``status.json`` of a run folder (``pretrain.json`` of a pretraining folder), or None.

    :param folder: the folder
    """
    for name in ("status.json", "pretrain.json"):
        path = Path(folder) / name
        if path.is_file():
            return read_json(path)
    return None


def has_pretrained_model(folder: str | Path, key: str) -> bool:
    """Whether ``folder`` holds the finished offline phase of pretraining key ``key`` (status done, ``model.zip``).

    :param folder: a ``pretrained/<key>`` folder
    :param key: the pretraining key
    """
    return is_done(folder, key) and (Path(folder) / "model.zip").is_file()


def is_done(folder: str | Path, config_hash: str) -> bool:
    """Whether the run (or pretraining) in ``folder`` finished with this config hash.

    :param folder: a run or pretraining folder
    :param config_hash: the expected hash
    """
    status = read_status(folder)
    return bool(status and status.get("status") == "done" and status.get("config_hash") == config_hash)


class StatusFile:
    """The status record of one job, with one entry per attempt (nothing of an earlier attempt is dropped).

    :param path: ``status.json`` or ``pretrain.json``
    :param config_hash: the job's config hash
    :param extra: fields stored with the record (e.g. the run id)
    """

    def __init__(self, path: str | Path, config_hash: str, extra: dict[str, Any] | None = None) -> None:
        self.path = Path(path)
        self.config_hash = config_hash
        if self.path.is_file():
            self.data = read_json(self.path)
            if self.data.get("config_hash") != config_hash:
                raise ResultsDirError(
                    f"{str(self.path)!r} belongs to another config (hash {str(self.data.get('config_hash'))[:12]}, "
                    f"expected {config_hash[:12]})"
                )
        else:
            self.data = {"config_hash": config_hash, "status": "pending", "attempts": []}
        self.data.update(extra or {})

    def start(self) -> None:
        """Record the start of an attempt."""
        for attempt in self.data["attempts"]:
            if attempt.get("status") == "running":
                attempt["status"] = "interrupted"
        self.data["attempts"].append(
            {"started": time.time(), "status": "running", "host": socket.gethostname(), "pid": os.getpid()}
        )
        self.data["status"] = "running"
        self._write()

    def finish(self, **fields: Any) -> None:
        """Record success.

        :param fields: extra fields of the attempt (e.g. ``resumed_from``)
        """
        self._end("done", fields)

    def fail(self, exc: BaseException) -> None:
        """Record a failure with its error and traceback.

        :param exc: the exception
        """
        self._end(
            "failed",
            {
                "error": f"{type(exc).__name__}: {exc}",
                "traceback": "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)),
            },
        )

    def update(self, **fields: Any) -> None:
        """Set top-level fields and write the record now, so that a reader sees them while the attempt runs.

        :param fields: JSON-compatible values
        """
        self.data.update(fields)
        self._write()

    def note(self, **fields: Any) -> None:
        """Add fields to the current attempt.

        :param fields: JSON-compatible values
        """
        self.data["attempts"][-1].update(fields)
        self._write()

    @property
    def attempt(self) -> int:
        """1-based number of the current attempt."""
        return len(self.data["attempts"])

    def _end(self, status: str, fields: dict[str, Any]) -> None:
        attempt = self.data["attempts"][-1]
        attempt.update(fields, ended=time.time(), status=status)
        self.data["status"] = status
        if status == "failed":
            self.data["error"] = fields.get("error")
        else:
            self.data.pop("error", None)
        self._write()

    def _write(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_json(self.path, self.data)
