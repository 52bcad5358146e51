"""How long a fresh process takes to reach its first compiled update, with Inductor's cache cold and then warm.

A grid starts one process per run, so what each process pays before it trains is a cost of every run. This script
starts ``--processes`` child processes one after the other, all pointed at the same compile cache
(``SB3_CFP_COMPILE_CACHE``; a fresh empty folder by default, so the first child compiles and the later ones load).
Each child imports the library, builds a model at the requested size (synthetic data, as
``updates_per_second.py``), and makes one compiled update of the O2O offline kind (critic and actor). The parent
records, per child, the wall time from starting it to the end of that first update (``to_first_update_s``: Python
start-up, imports, model building and the compilation or cache load; not the child's exit) and the child's own
split of it, and whether the cache held files when the child started.

Usage (on one pinned core)::

    taskset -c 1 python benchmarks/first_compiled_update.py --algo fql --width 128 --depth 2 --batch 128 \\
        --out benchmarks/measurements/first_compiled_update.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent


def child(args: argparse.Namespace) -> None:
    """Import, build and make one compiled update; print the split as one JSON line."""
    started = time.perf_counter()
    import torch as th

    th.set_num_threads(1)
    sys.path.insert(0, str(HERE))
    from updates_per_second import build, synthetic_dataset

    imported = time.perf_counter()
    shape = argparse.Namespace(
        width=args.width, depth=args.depth, batch=args.batch, obs_dim=40, action_dim=5, device="cpu",
        horizon=5, num_samples=32,
    )  # fmt: skip
    model = build(args.algo, "o2o", "fp32-compile", shape, synthetic_dataset(5000, 40, 5))
    model.policy.set_training_mode(True)
    built = time.perf_counter()
    batch = model.replay_buffer.sample(model.batch_size, source="offline")
    model._gradient_step(batch, critic=True, q_loss=True)
    if not model.compile_update:
        raise SystemExit("the compiled update fell back to eager: no compiled update was timed")
    done = time.perf_counter()
    split = {"imports_s": imported - started, "build_s": built - imported, "first_update_s": done - built}
    print(json.dumps({**split, "done_at": time.time()}), flush=True)  # before the interpreter's exit, not counted


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="fql", choices=["fql", "qc", "qcfql", "qcfql_nstep"])
    parser.add_argument("--width", type=int, default=128)
    parser.add_argument("--depth", type=int, default=2)
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--processes", type=int, default=3, help="children started one after the other")
    parser.add_argument("--cache-dir", type=Path, default=None, help="compile cache (default: a fresh empty folder)")
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args)
        return
    from updates_per_second import machine_record

    cache = args.cache_dir or Path(tempfile.mkdtemp(prefix="sb3_cfp_compile_cache_"))
    env = {**os.environ, "SB3_CFP_COMPILE_CACHE": str(cache), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    env.pop("TORCHINDUCTOR_CACHE_DIR", None)
    command = [sys.executable, str(Path(__file__).resolve()), "--child", "--algo", args.algo]
    command += ["--width", str(args.width), "--depth", str(args.depth), "--batch", str(args.batch)]
    runs: list[dict[str, Any]] = []
    for index in range(args.processes):
        files = sum(1 for path in cache.rglob("*") if path.is_file()) if cache.exists() else 0
        started = time.time()
        done = subprocess.run(command, env=env, capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"child {index} failed (exit {done.returncode}):\n{done.stderr[-3000:]}")
        split = json.loads(done.stdout.strip().splitlines()[-1])
        wall = split.pop("done_at") - started
        runs.append({"process": index, "cache_files_at_start": files, "to_first_update_s": wall, **split})
        print(f"process {index}: cache {'warm' if files else 'cold'} ({files} files), first compiled update after "
              f"{wall:.1f} s (imports {split['imports_s']:.1f}, model {split['build_s']:.1f}, "
              f"first update {split['first_update_s']:.1f})")  # fmt: skip
    if args.out is not None:
        affinity = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
        record = {
            "command": " ".join(sys.argv),
            "size": {"algo": args.algo, "width": args.width, "depth": args.depth, "batch": args.batch},
            "machine": machine_record(affinity),
            "load_average": os.getloadavg(),
            "cache_dir_given": args.cache_dir is not None,
            "runs": runs,
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
