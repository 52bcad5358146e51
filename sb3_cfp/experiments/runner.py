"""Run a grid: plan its jobs, skip what is finished, hand the rest to a backend, and report progress.

Two backends run the same jobs (:func:`sb3_cfp.experiments.jobs.execute`), one process per job with one torch
and one BLAS thread:

- ``local`` (default): a pool of worker processes (``spawn``), one per free core of this machine;
- ``ray``: Ray tasks (``num_cpus=1`` each) on ``ray.init(address=...)`` (an existing cluster; the results
  directory must then be on a filesystem every node sees) or on a local Ray instance.

A run that shares its offline phase with others depends on that phase's pretraining job; the local backend
submits it when the pretraining has finished, Ray passes the pretraining's result as a task argument, so it
schedules the dependency itself. Ray runs a task again whose worker died (:data:`RAY_RETRIES`); the job continues
from its newest checkpoint.

Before any worker starts, the jobs are checked (:mod:`sb3_cfp.experiments.preflight`), and one driver at a time
holds the results directory (:func:`~sb3_cfp.experiments.store.driver_lock`; a second one is refused).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from sb3_cfp.common.atomic import write_json
from sb3_cfp.experiments.grid import Grid, describe_runs
from sb3_cfp.experiments.jobs import execute, same_data
from sb3_cfp.experiments.store import (
    StatusFile,
    claim,
    driver_lock,
    import_pretrained,
    is_done,
    pretrain_dir,
    read_status,
    run_dir,
)
from sb3_cfp.parallel import SINGLE_THREAD_ENV, new_process_pool, sigterm_raises, single_threaded_env, stop_workers

BACKENDS: tuple[str, ...] = ("local", "ray", "serial")
"""``serial`` runs the jobs one after another in the calling process (for debugging and tests)."""

RAY_RETRIES = 3
"""Times Ray runs a task again whose worker died (killed, out of memory, node lost); the job continues from its
newest checkpoint. A job's own errors are recorded by the job and never retried."""


@dataclasses.dataclass
class Job:
    """One unit of work.

    :param job_id: ``pretrain/<key>`` or ``run/<run id>``
    :param kind: 'pretrain' or 'run'
    :param payload: what :func:`~sb3_cfp.experiments.jobs.execute` receives
    :param depends_on: the job id this one needs first (its pretraining), or None
    """

    job_id: str
    kind: str
    payload: dict[str, Any]
    depends_on: str | None = None

    @property
    def folder(self) -> Path:
        """The job's folder."""
        return Path(self.payload["dir"])


@dataclasses.dataclass
class GridSummary:
    """What a call of :func:`run_grid` did.

    :param total: runs in the grid
    :param skipped: runs already finished before this call
    :param done: runs finished by this call
    :param failed: run ids that failed in this call, with their errors
    :param pretrained: pretraining jobs run to the end by this call
    :param wall_s: duration of the call
    :param pretrain_failed: pretraining jobs that failed in this call (by pretraining key), with their errors
    """

    total: int
    skipped: int
    done: int
    failed: dict[str, str]
    pretrained: int
    wall_s: float
    pretrain_failed: dict[str, str] = dataclasses.field(default_factory=dict)


def plan_jobs(grid: Grid, root: str | Path) -> tuple[list[Job], int]:
    """The jobs still to run, and the number of runs already finished.

    A pretraining job is planned for a key only if one of its runs is unfinished; its runs depend on it.

    :param grid: the grid
    :param root: its results directory
    """
    from sb3_cfp.experiments.checkpoints import discard_checkpoints

    root = Path(root)
    jobs: list[Job] = []
    finished = 0
    for key, runs in grid.pretrain_groups().items():
        todo = [r for r in runs if not is_done(run_dir(root, r), r.config_hash)]
        for run in runs:
            if run not in todo:  # a driver killed between a run's end and its clean-up left its checkpoints
                discard_checkpoints(run_dir(root, run))
        finished += len(runs) - len(todo)
        if not todo:
            continue
        dependency = None
        if grid.reuse_pretrained:
            folder = pretrain_dir(root, key)
            dependency = f"pretrain/{key}"
            jobs.append(
                Job(
                    dependency,
                    "pretrain",
                    {
                        "job_id": dependency,
                        "kind": "pretrain",
                        "dir": str(folder),
                        "config": todo[0].to_dict(),
                        "shared_by": len(runs),
                    },
                )
            )
        for run in todo:
            job_id = f"run/{run.run_id}"
            jobs.append(
                Job(
                    job_id,
                    "run",
                    {
                        "job_id": job_id,
                        "kind": "run",
                        "dir": str(run_dir(root, run)),
                        "config": run.to_dict(),
                        "pretrained_dir": str(pretrain_dir(root, key)) if grid.reuse_pretrained else None,
                    },
                    depends_on=dependency,
                )
            )
    return jobs, finished


def attach_data_files(jobs: Sequence[Job], origin: str) -> None:
    """Pre-flight the jobs (:func:`~sb3_cfp.experiments.preflight.check_runs`) and give each the data files it
    reads (``payload["data_files"]``), whose SHA-256 and size it records.

    :param jobs: the planned jobs
    :param origin: how an error names the grid
    :raises PreflightError: naming every env that cannot be made and every dataset that is missing or does not fit
    """
    from sb3_cfp.experiments.grid import RunConfig
    from sb3_cfp.experiments.preflight import check_runs, data_key

    configs = [RunConfig.from_dict(job.payload["config"]) for job in jobs]
    files = check_runs(configs, origin)
    for job, config in zip(jobs, configs):
        job.payload["data_files"] = files[data_key(config)]


def refuse_new_data(
    grid: Grid,
    root: Path,
    jobs: Sequence[Job],
    allow_mixed_data: bool = False,
    printer: Callable[[str], None] | None = print,
) -> None:
    """Refuse to add runs on other data files than the grid's finished runs of the same task were made on.

    A report refuses such a grid (:func:`~sb3_cfp.experiments.report.refuse_mixed_data`), so the runs would be spent
    for nothing; this says so before any starts. Files are compared by content (size and SHA-256), not by path.

    :param grid: the grid
    :param root: its results directory
    :param jobs: the planned jobs, their data files attached (:func:`attach_data_files`)
    :param allow_mixed_data: go on anyway, with a warning (each run's record keeps the files it trained on)
    :param printer: where the warning goes
    :raises PreflightError: naming the finished runs, their files and the files now
    """
    from sb3_cfp.datasets.provenance import file_records
    from sb3_cfp.experiments.grid import RunConfig
    from sb3_cfp.experiments.preflight import PreflightError, data_key
    from sb3_cfp.experiments.store import read_json

    now: dict[str, list[dict[str, Any]]] = {}
    for job in jobs:
        key = data_key(RunConfig.from_dict(job.payload["config"]))
        if key not in now:
            now[key] = file_records(job.payload["data_files"])
    changed: list[str] = []
    for run in grid.runs:
        folder, key = run_dir(root, run), data_key(run)
        if key not in now or not is_done(folder, run.config_hash) or not (folder / "evaluations.json").is_file():
            continue
        earlier = read_json(folder / "evaluations.json").get("data")
        if earlier is not None and not same_data(earlier, now[key]):
            then = ", ".join(f"{r['path']} (sha256 {r['sha256'][:12]})" for r in earlier)
            changed.append(f"{run.run_id}: {then}")
    if not changed:
        return
    files = ", ".join(f"{r['path']} (sha256 {r['sha256'][:12]})" for records in now.values() for r in records)
    message = (
        f"grid {grid.name!r}: {len(changed)} finished run(s) trained on other data files than those there now "
        f"({files}): " + "; ".join(changed)
    )
    if not allow_mixed_data:
        raise PreflightError(
            f"{message}. Nothing was started: a report refuses runs of one task on different data. Put the earlier "
            "files back, or pass --allow-mixed-data to add runs on the new files anyway (each run records its files)"
        )
    warning = f"[{grid.name}] warning: {message}; continuing on the files there now (--allow-mixed-data)"
    (printer or (lambda line: print(line, file=sys.stderr, flush=True)))(warning)


def free_cores() -> int:
    """Cores this process may use (its affinity mask) minus those busy with other work (the 1-minute load
    average, rounded down), at least 1."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    busy = int(math.floor(os.getloadavg()[0])) if hasattr(os, "getloadavg") else 0
    return max(1, min(cores, cores - busy))


# ------------------------------------------------------------------------------------------------------ progress
class Progress:
    """Counts of the grid's runs (finished before / done / running / failed / pending) and an ETA.

    ``running`` is read from the jobs' status files (a job marks itself running when it starts), so it is exact on
    both backends. The ETA is the work left divided by the parallelism: each job left counts the mean wall time of
    the jobs of its kind (pretraining or run) finished in this call, less the time it has been running; a
    pretraining job whose model is already on disk (a resumed grid, or models copied from another grid with the
    same keys) counts nothing, since it will be skipped.

    :param root: the results directory (``progress.json`` is written there)
    :param name: the grid's name
    :param total_runs: runs in the grid
    :param skipped: runs finished before this call
    :param jobs: the planned jobs
    :param parallelism: worker processes
    :param printer: where progress lines go (None: nowhere)
    """

    def __init__(
        self,
        root: Path,
        name: str,
        total_runs: int,
        skipped: int,
        jobs: Sequence[Job],
        parallelism: int,
        printer: Callable[[str], None] | None,
    ) -> None:
        self.root, self.name, self.total_runs, self.skipped = root, name, total_runs, skipped
        self.jobs = {job.job_id: job for job in jobs}
        self.parallelism = max(1, parallelism)
        self.printer = printer
        self.results: dict[str, dict[str, Any]] = {}
        self.start = time.time()
        self._last_line = ""
        self._last_print = 0.0

    def finish(self, result: dict[str, Any]) -> None:
        """Record a finished job.

        :param result: what :func:`~sb3_cfp.experiments.jobs.execute` returned
        """
        self.results[result["job_id"]] = result
        if result["status"] != "done" and self.printer is not None:
            self.printer(f"[{self.name}] FAILED {result['job_id']}: {result['error']}")
        self.report(force=True)

    def counts(self) -> dict[str, Any]:
        """The current counts and ETA."""
        runs = [j for j in self.jobs.values() if j.kind == "run"]
        done = sum(1 for j in runs if self.results.get(j.job_id, {}).get("status") == "done")
        failed = sum(1 for j in runs if self.results.get(j.job_id, {}).get("status") == "failed")
        running = 0
        left: list[tuple[str, float]] = []  # (kind, seconds it has run) of every job still to finish
        now = time.time()
        for job in self.jobs.values():
            if job.job_id in self.results:
                continue
            status = read_status(job.folder)
            attempts = (status or {}).get("attempts") or [{}]
            state = (status or {}).get("status")
            if state == "running" and attempts[-1].get("started", 0) >= self.start:
                running += 1
                left.append((job.kind, now - attempts[-1]["started"]))
            elif not (job.kind == "pretrain" and state == "done"):
                left.append((job.kind, 0.0))
        pretrain = [j for j in self.jobs.values() if j.kind == "pretrain"]
        pretrain_states = [self.results[j.job_id]["status"] for j in pretrain if j.job_id in self.results]
        return {
            "grid": self.name,
            "runs_total": self.total_runs,
            "runs_finished_before": self.skipped,
            "runs_done": done,
            "runs_failed": failed,
            "jobs_running": running,
            "runs_pending": len(runs) - done - failed,
            "pretraining_done": pretrain_states.count("done"),
            "pretraining_failed": len(pretrain_states) - pretrain_states.count("done"),
            "pretraining_total": len(pretrain),
            "elapsed_s": now - self.start,
            "eta_s": self._eta(left),
            "updated": now,
        }

    def _eta(self, left: Sequence[tuple[str, float]]) -> float | None:
        walls: dict[str, list[float]] = {}
        for job_id, result in self.results.items():
            if not result.get("skipped") and "wall_s" in result:
                walls.setdefault(self.jobs[job_id].kind, []).append(result["wall_s"])
        if not walls or not left:
            return None
        every = [w for values in walls.values() for w in values]
        mean = {kind: sum(values) / len(values) for kind, values in walls.items()}
        fallback = sum(every) / len(every)
        return sum(max(0.0, mean.get(kind, fallback) - ran) for kind, ran in left) / self.parallelism

    def report(self, force: bool = False) -> None:
        """Write ``progress.json``; print a line when the counts changed (or every 60 s).

        :param force: print even if nothing changed
        """
        counts = self.counts()
        write_json(self.root / "progress.json", counts)
        eta = "?" if counts["eta_s"] is None else _duration(counts["eta_s"])
        line = (
            f"[{self.name}] runs: {counts['runs_finished_before'] + counts['runs_done']}/{self.total_runs} done "
            f"({counts['runs_finished_before']} before), {counts['jobs_running']} jobs running, "
            f"{counts['runs_failed']} failed | pretraining {counts['pretraining_done']}/{counts['pretraining_total']}"
            f"{_failed(counts['pretraining_failed'])} | elapsed {_duration(counts['elapsed_s'])}, ETA {eta}"
        )
        state = line.split(" | elapsed")[0]
        now = time.time()
        if self.printer is not None and (state != self._last_line or force or now - self._last_print > 60):
            self.printer(line)
            self._last_line, self._last_print = state, now


def _failed(count: int) -> str:
    """``, N failed`` for a count of failed jobs, nothing for none."""
    return f", {count} failed" if count else ""


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}h{minutes:02d}m{secs:02d}s" if hours else f"{minutes}m{secs:02d}s"


# ------------------------------------------------------------------------------------------------------ backends
def _fail_unstarted(job: Job, reason: str) -> dict[str, Any]:
    """Record a job as failed without running it (its worker died, or its dependency failed)."""
    from sb3_cfp.experiments.grid import RunConfig

    config = RunConfig.from_dict(job.payload["config"])
    if job.kind == "run":
        status = StatusFile(job.folder / "status.json", config.config_hash, {"run_id": config.run_id})
    else:
        status = StatusFile(job.folder / "pretrain.json", config.pretrain_key, {"pretrain_key": config.pretrain_key})
    if status.data["attempts"] and status.data["attempts"][-1].get("status") == "running":
        status.fail(RuntimeError(reason))
    else:
        status.start()
        status.fail(RuntimeError(reason))
    return {"job_id": job.job_id, "kind": job.kind, "status": "failed", "error": reason, "wall_s": 0.0}


def run_serial(jobs: Sequence[Job], progress: Progress) -> None:
    """Run the jobs one after another in this process (pretraining jobs first).

    :param jobs: the planned jobs
    :param progress: the progress tracker
    """
    results: dict[str, dict[str, Any]] = {}
    for job in sorted(jobs, key=lambda j: j.kind != "pretrain"):
        dependency = results.get(job.depends_on) if job.depends_on else None
        results[job.job_id] = execute(job.payload, dependency)
        progress.finish(results[job.job_id])


def run_local(jobs: Sequence[Job], workers: int, progress: Progress, poll_s: float = 5.0) -> None:
    """Run the jobs in a pool of ``workers`` processes, each job once its dependency has finished (runs that can
    start go before pretraining jobs).

    :param jobs: the planned jobs
    :param workers: pool size
    :param progress: the progress tracker
    :param poll_s: seconds between progress updates while nothing finishes
    """
    pending = {job.job_id: job for job in jobs}
    results: dict[str, dict[str, Any]] = {}
    pool = new_process_pool(workers)
    futures: dict[Future, Job] = {}

    def submit_ready() -> None:
        # at most one job per worker in flight; runs whose pretraining is done go first, so results come early
        ready = [j for j in pending.values() if j.depends_on is None or j.depends_on in results]
        ready.sort(key=lambda j: j.kind == "pretrain")
        for job in ready[: max(0, workers - len(futures))]:
            dependency = results.get(job.depends_on) if job.depends_on else None
            futures[pool.submit(execute, job.payload, dependency)] = job
            del pending[job.job_id]

    with single_threaded_env(), sigterm_raises():  # workers start single-threaded; SIGTERM runs the cleanup below
        try:
            submit_ready()
            while futures:
                finished, _ = wait(list(futures), timeout=poll_s, return_when=FIRST_COMPLETED)
                broken = False
                for future in finished:
                    job = futures.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool:
                        broken = True
                        futures[future] = job
                        continue
                    results[job.job_id] = result
                    progress.finish(result)
                if broken:
                    # a worker died (killed, out of memory): jobs it was running are failed, the others re-queued
                    pool.shutdown(wait=False, cancel_futures=True)
                    for job in list(futures.values()):
                        status = read_status(job.folder)
                        if status and status.get("status") == "running":
                            result = _fail_unstarted(job, "its worker process died")
                            results[job.job_id] = result
                            progress.finish(result)
                        else:
                            pending[job.job_id] = job
                    futures.clear()
                    pool = new_process_pool(workers)
                submit_ready()
                progress.report()
            if pending:  # cannot happen with planned jobs: every dependency is a planned job
                raise RuntimeError(f"jobs left whose dependency never ran: {sorted(pending)}")
        except BaseException:
            # Ctrl-C, SIGTERM or an error here: stop the running jobs (they resume from their checkpoints on the next
            # call) rather than leave them running without a driver
            stop_workers(pool)
            raise
        pool.shutdown(wait=True)


def run_ray(
    jobs: Sequence[Job], progress: Progress, address: str | None, num_cpus: int | None, poll_s: float = 5.0
) -> None:
    """Run the jobs as Ray tasks (one CPU each); a run's task takes its pretraining's result as an argument.

    :param jobs: the planned jobs
    :param progress: the progress tracker
    :param address: ``ray.init`` address of an existing cluster (e.g. ``auto`` or ``ray://host:10001``); None
        starts a local Ray instance
    :param num_cpus: CPUs of the local instance (None: Ray's default); ignored with ``address``
    :param poll_s: seconds between progress updates while nothing finishes
    """
    try:
        import ray
    except ImportError as exc:
        raise ImportError("the ray backend needs Ray: pip install 'sb3-cfp[experiments]'") from exc
    started_here = not ray.is_initialized()
    if started_here:
        runtime_env = {"env_vars": dict(SINGLE_THREAD_ENV)}  # Ray's workers: the same thread variables
        if address is not None:
            ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, runtime_env=runtime_env, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES, retry_exceptions=False)(execute)
        refs: dict[str, Any] = {}
        ordered = sorted(jobs, key=lambda j: j.kind != "pretrain")  # a dependency is submitted before its runs
        owner: dict[Any, Job] = {}
        for job in ordered:
            dependency = refs.get(job.depends_on) if job.depends_on else None
            ref = task.remote(job.payload, dependency)
            refs[job.job_id] = ref
            owner[ref] = job
        remaining = list(owner)
        while remaining:
            ready, remaining = ray.wait(remaining, num_returns=1, timeout=poll_s)
            for ref in ready:
                try:
                    result = ray.get(ref)
                except Exception as exc:  # its worker died more than RAY_RETRIES times
                    result = _fail_unstarted(owner[ref], f"its Ray task died: {type(exc).__name__}: {exc}")
                progress.finish(result)
            progress.report()
    finally:
        if started_here:
            ray.shutdown()


# ------------------------------------------------------------------------------------------------------ entry
def run_grid(
    grid: Grid,
    out: str | Path,
    backend: str = "local",
    workers: int | None = None,
    ray_address: str | None = None,
    printer: Callable[[str], None] | None = print,
    pretrained_from: str | Path | None = None,
    allow_mixed_data: bool = False,
) -> GridSummary:
    """Run every unfinished run of ``grid`` into the results directory ``out``.

    Finished runs (same config hash) are skipped, interrupted ones continue from their newest checkpoint,
    failed ones are tried again (their earlier attempts stay in ``status.json``). A failing run is recorded and
    does not stop the grid.

    :param grid: the grid (:func:`~sb3_cfp.experiments.grid.load_grid`)
    :param out: results directory (created; refused if it holds another grid)
    :param backend: 'local', 'ray' or 'serial' (in this process, one job after another)
    :param workers: local: pool size (default :func:`free_cores`); ray: CPUs of a local instance (default: Ray's)
    :param ray_address: ray: address of an existing cluster (None: a local instance)
    :param printer: where progress lines go (None: silent)
    :param pretrained_from: another results directory whose finished pretrained models with this grid's keys are
        copied in first (:func:`~sb3_cfp.experiments.store.import_pretrained`), so their runs skip the offline phase
    :param allow_mixed_data: add runs even where the grid's finished runs of the same task trained on other data
        files (:func:`refuse_new_data`; otherwise a :class:`~sb3_cfp.experiments.preflight.PreflightError`)
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    start = time.time()
    root = claim(Path(out).absolute(), grid)  # jobs get absolute paths (Ray workers need not share our cwd)
    with driver_lock(root):
        if pretrained_from is not None:
            copied = import_pretrained(root, grid, pretrained_from)
            if printer is not None:
                printer(f"[{grid.name}] {len(copied)} pretrained models copied from {pretrained_from}")
        jobs, skipped = plan_jobs(grid, root)
        attach_data_files(jobs, f"grid {grid.name!r}")  # pre-flight: raises before any worker starts
        refuse_new_data(grid, root, jobs, allow_mixed_data, printer)
        if backend == "local":
            parallelism = workers or free_cores()
        elif backend == "serial":
            parallelism = 1
        else:
            parallelism = workers or os.cpu_count() or 1
        if printer is not None:
            printer(
                f"[{grid.name}] {describe_runs(grid.runs)}; {skipped} finished before; "
                f"{sum(j.kind == 'run' for j in jobs)} runs and {sum(j.kind == 'pretrain' for j in jobs)} "
                f"pretraining jobs to do on the {backend} backend ({parallelism} workers)"
            )
        progress = Progress(root, grid.name, len(grid.runs), skipped, jobs, parallelism, printer)
        if jobs:
            if backend == "local":
                run_local(jobs, parallelism, progress)
            elif backend == "serial":
                run_serial(jobs, progress)
            else:
                run_ray(jobs, progress, ray_address, workers)
        progress.report(force=True)
    results = progress.results

    def failures(kind: str) -> dict[str, str]:
        return {
            job_id.removeprefix(f"{kind}/"): r["error"]
            for job_id, r in results.items()
            if r["status"] != "done" and r["kind"] == kind
        }

    return GridSummary(
        total=len(grid.runs),
        skipped=skipped,
        done=sum(1 for r in results.values() if r["kind"] == "run" and r["status"] == "done"),
        failed=failures("run"),
        pretrained=sum(
            1 for r in results.values() if r["kind"] == "pretrain" and r["status"] == "done" and not r.get("skipped")
        ),
        wall_s=time.time() - start,
        pretrain_failed=failures("pretrain"),
    )
