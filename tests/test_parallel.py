"""The shared process pool: spawned single-threaded workers that end with their driver, or when the block fails."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sb3_cfp.parallel import SINGLE_THREAD_ENV, new_process_pool, process_pool

REPO = Path(__file__).resolve().parents[1]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (exited, not yet reaped) counts as gone
        return not Path(f"/proc/{pid}/stat").read_text().split(") ")[-1].startswith("Z")
    except OSError:
        return True


def _gone_within(pid: int, seconds: float) -> bool:
    deadline = time.time() + seconds
    while _alive(pid) and time.time() < deadline:
        time.sleep(0.1)
    return not _alive(pid)


def test_workers_start_single_threaded_and_the_driver_env_is_restored(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OMP_NUM_THREADS", "8")
    with process_pool(2) as pool:
        seen = list(pool.map(os.getenv, list(SINGLE_THREAD_ENV)))
        assert pool.submit(os.getpid).result() != os.getpid()
    assert seen == ["1"] * len(SINGLE_THREAD_ENV)
    assert os.environ["OMP_NUM_THREADS"] == "8"


def test_an_error_in_the_block_stops_the_running_workers() -> None:
    with pytest.raises(KeyboardInterrupt):
        with process_pool(1) as pool:
            worker = pool.submit(os.getpid).result()
            pool.submit(time.sleep, 60)
            raise KeyboardInterrupt
    assert _gone_within(worker, 15), "the worker kept running after the driver's block failed"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_driver_takes_its_workers_with_it(signum: int) -> None:
    code = (
        "import os, time\nfrom sb3_cfp.parallel import process_pool\n"
        "with process_pool(1) as pool:\n"
        "    print(pool.submit(os.getpid).result(), flush=True)\n"
        "    pool.submit(time.sleep, 120)\n"
        "    time.sleep(120)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    driver = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
    worker = None
    try:
        assert driver.stdout is not None
        worker = int(driver.stdout.readline())
        driver.send_signal(signum)
        driver.wait(timeout=30)
        assert _gone_within(worker, 15), "the worker kept running after its driver died"
    finally:
        if driver.poll() is None:
            driver.kill()
        if worker is not None and _alive(worker):
            os.kill(worker, signal.SIGKILL)
    assert driver.returncode == (-signal.SIGKILL if signum == signal.SIGKILL else 128 + signal.SIGTERM)


def test_a_pool_needs_a_worker() -> None:
    with pytest.raises(ValueError, match="at least 1 worker, got 0"):
        new_process_pool(0)
