"""One process pool for the package's parallel work: spawned, single-threaded workers that end with their driver.

The experiments runner (the runs of a grid), the quickstart (its algorithms side by side) and the OGBench
play-data generator (episodes) all use :func:`process_pool` (or :func:`new_process_pool`), a
:class:`concurrent.futures.ProcessPoolExecutor` with three guarantees:

- **spawned** workers: fresh interpreters, which read the thread variables before numpy or torch start threads;
- **single-threaded** workers: :data:`SINGLE_THREAD_ENV` is set while workers start (two multi-threaded torch
  processes on two cores slow each other down 10-40x; unpinned OpenBLAS threads spin);
- **bound to the driver**: a worker ends when the process that made the pool ends, however it ends (killed
  included, :func:`bind_to_driver`), and :func:`stop_workers` ends the running ones when the driver stops on an
  error, Ctrl-C or SIGTERM (:func:`sigterm_raises` turns SIGTERM into ``SystemExit(143)`` so that cleanup runs).

This module imports nothing of the package, so that every layer may use it.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

SINGLE_THREAD_ENV: dict[str, str] = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""The thread variables a worker starts with (read by numpy's BLAS and torch when they load)."""

PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal the kernel sends a process when its parent dies (Linux)."""


@contextlib.contextmanager
def single_threaded_env() -> Iterator[None]:
    """Set :data:`SINGLE_THREAD_ENV` while the block runs (processes spawned meanwhile inherit it), then restore."""
    saved = {var: os.environ.get(var) for var in SINGLE_THREAD_ENV}
    os.environ.update(SINGLE_THREAD_ENV)
    try:
        yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def bind_to_driver(driver_pid: int, poll_s: float = 1.0) -> None:
    """Make this worker end when its driver ends, however the driver ends (killed included).

    Otherwise a killed driver leaves its workers running their jobs, and a new driver on the same results
    directory would run the same jobs beside them. On Linux the kernel sends the worker SIGTERM when its parent dies
    (``PR_SET_PDEATHSIG``); elsewhere a daemon thread watches the parent pid.

    :param driver_pid: the pid of the driver process that made the pool
    :param poll_s: seconds between parent checks of the watcher used outside Linux
    """
    linux = sys.platform.startswith("linux")
    if linux:
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))
    if os.getppid() != driver_pid:  # the driver died before the line above took effect
        os._exit(1)
    if not linux:

        def watch() -> None:
            while os.getppid() == driver_pid:
                time.sleep(poll_s)
            os.kill(os.getpid(), signal.SIGTERM)

        threading.Thread(target=watch, name="driver-watch", daemon=True).start()


def _start_worker(driver_pid: int, initializer: Callable[..., Any] | None, initargs: Sequence[Any]) -> None:
    bind_to_driver(driver_pid)
    if initializer is not None:
        initializer(*initargs)


def new_process_pool(
    workers: int, initializer: Callable[..., Any] | None = None, initargs: Sequence[Any] = ()
) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes bound to this one (see the module docstring).

    Workers start when jobs are submitted, so submit inside :func:`single_threaded_env` (or use
    :func:`process_pool`, which does).

    :param workers: pool size (>= 1)
    :param initializer: run in each worker after it is bound to the driver (e.g. to build a per-worker env)
    :param initargs: its arguments
    :raises ValueError: for ``workers < 1``
    """
    if workers < 1:
        raise ValueError(f"a process pool needs at least 1 worker, got {workers}")
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_start_worker,
        initargs=(os.getpid(), initializer, tuple(initargs)),
    )


def stop_workers(pool: ProcessPoolExecutor, timeout_s: float = 10.0) -> None:
    """Cancel a pool's queued jobs, terminate its running workers and wait for them.

    :param pool: the pool
    :param timeout_s: seconds to wait for each worker
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout_s)


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """In the main thread, turn SIGTERM into ``SystemExit(143)`` while the block runs, so that cleanup runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def process_pool(
    workers: int, initializer: Callable[..., Any] | None = None, initargs: Sequence[Any] = ()
) -> Iterator[ProcessPoolExecutor]:
    """:func:`new_process_pool` for the duration of a block, with the thread variables pinned and SIGTERM raising.

    On leaving normally the pool is shut down after its jobs; on an error, Ctrl-C or SIGTERM the running workers
    are terminated first (:func:`stop_workers`).

    :param workers: pool size (>= 1)
    :param initializer: run in each worker after it is bound to the driver
    :param initargs: its arguments
    """
    with single_threaded_env(), sigterm_raises():
        pool = new_process_pool(workers, initializer, initargs)
        try:
            yield pool
        except BaseException:
            stop_workers(pool)
            raise
        pool.shutdown(wait=True)
