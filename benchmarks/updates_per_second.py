"""Gradient updates per second of every algorithm, per precision mode, measured paired in one process.

For each algorithm family (FQL, QC, QCFQL, QCFQL-nstep) and each mode (``fp32`` eager, the default; ``bf16`` and
``fp32`` with ``compile_update``; ...), one model per (family, paradigm, mode) is built at the requested sizes and
its update timed in round-robin windows: every (mode, update) pair runs for ``--window-seconds`` in each of
``--windows`` rounds, so that a disturbance of the machine hits all of them alike. Two updates are timed:

- ``o2o``: the O2O offline update (critic + actor, the O2O class);
- ``cfp``: the CFP offline update (actor only, no critic, the ``*_CFP`` class).

The report gives, per mode: the median updates/s (and min..max over the windows), the speed-up over the first mode
(the fp32 baseline by default) in the same windows, the CFP/O2O cost ratio (the time of a CFP offline update over
the time of an O2O offline update, i.e. O2O rate / CFP rate), and the achieved GFLOP/s.

FLOP model: matmul FLOPs only (2 * M * N * K per product, forward and backward), counted once per update type with
``torch.utils.flop_counter`` on one eager fp32 update of the model; elementwise work (GELU, LayerNorm, Adam) is
not counted. Achieved GFLOP/s = counted FLOPs * updates/s.

Data are synthetic (obs 40, action 5 by default: the OGBench Scene / cube-double sizes) so that no simulator or
dataset is needed; the cost of an update does not depend on the values. Every timed update includes replay
sampling.

Usage (on one pinned core; JAX-free, so ``taskset`` only isolates the run from other work)::

    taskset -c 0 python benchmarks/updates_per_second.py --algos fql qcfql qc   # fp32, fp32-compile (+ bf16-compile)
    python benchmarks/updates_per_second.py --width 64 --depth 2 --batch 64 --windows 2 --window-seconds 1
    python benchmarks/updates_per_second.py --device cuda --modes fp32 fp32-compile bf16-compile
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces

from sb3_cfp import registry
from sb3_cfp.common.compiled_update import configure_compile_cache
from sb3_cfp.common.precision import NATIVE_BF16_FLAGS, bf16_is_emulated, cpu_flags, read_cpuinfo
from sb3_cfp.datasets import OfflineDataset

MODES: dict[str, dict[str, Any]] = {
    "fp32": {},
    "fp32-compile": {"compile_update": True},
    "bf16": {"precision": "bf16"},
    "bf16-compile": {"precision": "bf16", "compile_update": True},
}
"""Mode name -> constructor arguments (fused Adam is the default in every mode)."""


class ShapeEnv(gym.Env):
    """An env with the right spaces and trivial dynamics (only used to build the models)."""

    def __init__(self, obs_dim: int, action_dim: int) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (action_dim,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):  # type: ignore[override]
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):  # type: ignore[override]
        return np.zeros(self.observation_space.shape, np.float32), -1.0, False, False, {}


def synthetic_dataset(n: int, obs_dim: int, action_dim: int, episode_length: int = 1000) -> OfflineDataset:
    """Random transitions with episode ends every ``episode_length`` rows.

    :param n: transitions
    :param obs_dim: observation features
    :param action_dim: action features
    :param episode_length: rows per episode
    """
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(n, obs_dim)).astype(np.float32)
    return OfflineDataset(
        observations=obs,
        actions=rng.uniform(-1, 1, (n, action_dim)).astype(np.float32),
        rewards=-np.ones(n, np.float32),
        next_observations=np.roll(obs, -1, axis=0),
        terminals=(np.arange(n) % episode_length == episode_length - 1).astype(np.float32),
        masks=np.ones(n, np.float32),
        name="synthetic",
    )


def build(family: str, paradigm: str, mode: str, args: argparse.Namespace, dataset: OfflineDataset) -> Any:
    """A model of ``family`` in ``paradigm`` with the mode's options, its offline data loaded."""
    cls = registry.sibling(family, paradigm).load()
    kwargs: dict[str, Any] = dict(
        dataset=dataset,
        batch_size=args.batch,
        policy_kwargs=dict(net_arch=[args.width] * args.depth, n_critics=2),
        buffer_size=1000,
        seed=0,
        device=args.device,
        **MODES[mode],
    )
    if family == "qc":
        kwargs["num_samples"] = args.num_samples
    if family != "fql":
        kwargs["horizon"] = args.horizon
    model = cls("MlpPolicy", ShapeEnv(args.obs_dim, args.action_dim), **kwargs)
    model.ensure_offline_data()
    return model


def count_flops(model: Any, critic: bool) -> float:
    """Matmul FLOPs of one eager fp32 update of ``model`` (see the module docstring)."""
    from torch.utils.flop_counter import FlopCounterMode

    batch = model.replay_buffer.sample(model.batch_size, source="offline")
    with FlopCounterMode(display=False) as counter:
        model._gradient_step(batch, critic=critic, q_loss=critic)
    return float(counter.get_total_flops())


def make_step(model: Any, critic: bool) -> Any:
    def step() -> None:
        batch = model.replay_buffer.sample(model.batch_size, source="offline")
        model._gradient_step(batch, critic=critic, q_loss=critic)

    return step


def synchronize(device: str) -> None:
    if device.startswith("cuda"):
        th.cuda.synchronize()


def benchmark(family: str, args: argparse.Namespace, dataset: OfflineDataset) -> dict[str, Any]:
    """Paired round-robin windows over (mode, update type) for one family."""
    steps: dict[tuple[str, str], Any] = {}
    flops: dict[str, float] = {}
    warmup_s: dict[str, dict[str, float]] = {}
    for mode in args.modes:
        for update, paradigm in (("o2o", "o2o"), ("cfp", "cfp")):
            model = build(family, paradigm, mode, args, dataset)
            if update not in flops:
                flops[update] = count_flops(build(family, paradigm, "fp32", args, dataset), critic=update == "o2o")
            step = make_step(model, critic=update == "o2o")
            start = time.perf_counter()
            for _ in range(args.warmup):  # compilation (when asked) and warm-up
                step()
            synchronize(args.device)
            warmup_s.setdefault(mode, {})[update] = time.perf_counter() - start
            print(f"  [{family} {mode} {update}] {args.warmup} warm-up updates: {warmup_s[mode][update]:.1f} s")
            steps[(mode, update)] = step
    rates: dict[tuple[str, str], list[float]] = {key: [] for key in steps}
    for window in range(args.windows):
        for key, step in steps.items():
            synchronize(args.device)
            count, start = 0, time.perf_counter()
            while time.perf_counter() - start < args.window_seconds or count < 2:
                step()
                count += 1
            synchronize(args.device)
            rates[key].append(count / (time.perf_counter() - start))
        print(f"  [{family}] window {window + 1}/{args.windows}")
    # the first warm-up update of a compiled mode includes its compilation (or the load from a warm cache)
    result: dict[str, Any] = {"flops": flops, "warmup_s": warmup_s, "modes": {}}
    base = {u: statistics.median(rates[(args.modes[0], u)]) for u in ("o2o", "cfp")}
    for mode in args.modes:
        row: dict[str, Any] = {}
        for update in ("o2o", "cfp"):
            values = rates[(mode, update)]
            median = statistics.median(values)
            row[update] = {
                "median": median,
                "min": min(values),
                "max": max(values),
                "windows": values,
                "speedup": median / base[update],
                "gflops": median * flops[update] / 1e9,
            }
        row["cfp_over_o2o_cost"] = row["o2o"]["median"] / row["cfp"]["median"]
        result["modes"][mode] = row
    return result


def print_report(results: dict[str, Any], args: argparse.Namespace) -> None:
    print(
        f"\n{args.depth}x{args.width}, batch {args.batch}, obs {args.obs_dim}, action {args.action_dim}, "
        f"h {args.horizon}, N {args.num_samples}; {th.get_num_threads()} torch thread(s); device {args.device}; "
        f"modes {args.modes} (speed-up relative to {args.modes[0]}); {args.windows} windows x {args.window_seconds} s"
    )
    print("FLOP model: matmul FLOPs of one eager fp32 update (flop_counter); elementwise work not counted")
    header = f"{'algorithm':<12} {'mode':<13} {'update':<5} {'upd/s':>8} {'min..max':>15} {'x base':>7} {'GFLOP/s':>8}"
    print(header)
    for family, result in results.items():
        for mode, row in result["modes"].items():
            for update in ("o2o", "cfp"):
                r = row[update]
                print(
                    f"{family:<12} {mode:<13} {update:<5} {r['median']:>8.2f} {r['min']:>7.2f}..{r['max']:<7.2f} "
                    f"{r['speedup']:>7.2f} {r['gflops']:>8.0f}"
                )
            print(f"{'':<12} {mode:<13} CFP/O2O cost ratio {row['cfp_over_o2o_cost']:.3f}")
        print(
            f"{'':<12} FLOPs per update: O2O {result['flops']['o2o'] / 1e9:.2f} GFLOP, "
            f"CFP {result['flops']['cfp'] / 1e9:.2f} GFLOP"
        )


def machine_record(affinity: list[int] | None) -> dict[str, Any]:
    """What decides the speed of the CPU path: the model, torch's vector capability and the hardware-bf16 flags."""
    cpuinfo = read_cpuinfo() or ""
    flags = cpu_flags(cpuinfo)
    model = next((line.split(":", 1)[1].strip() for line in cpuinfo.splitlines() if line.startswith("model name")), "")
    return {
        "platform": platform.platform(),
        "cpu_model": model or platform.processor(),
        "torch_cpu_capability": th.backends.cpu.get_cpu_capability(),
        "hardware_bf16_flags": sorted((flags or set()) & set(NATIVE_BF16_FLAGS)),
        "bf16_emulated": bf16_is_emulated(flags) if flags is not None else None,
        "cpu_affinity": affinity,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=list(registry.FAMILIES), choices=registry.FAMILIES)
    parser.add_argument(
        "--modes",
        nargs="+",
        default=None,
        choices=list(MODES),
        help="default: fp32 and fp32-compile, plus bf16-compile on a GPU or a CPU with hardware bf16",
    )
    parser.add_argument("--width", type=int, default=512)
    parser.add_argument("--depth", type=int, default=4)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--obs-dim", type=int, default=40)
    parser.add_argument("--action-dim", type=int, default=5)
    parser.add_argument("--horizon", type=int, default=5)
    parser.add_argument("--num-samples", type=int, default=32)
    parser.add_argument("--windows", type=int, default=5)
    parser.add_argument("--window-seconds", type=float, default=8.0)
    parser.add_argument("--warmup", type=int, default=3, help="untimed updates first (they include compilation)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1: one core)")
    parser.add_argument("--device", default="cpu", help="cpu or cuda (TF32 matmuls are switched on for CUDA)")
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    machine = machine_record(sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None)
    if args.modes is None:
        native_bf16 = args.device.startswith("cuda") or machine["bf16_emulated"] is False
        args.modes = ["fp32", "fp32-compile"] + (["bf16-compile"] if native_bf16 else [])
    if args.device.startswith("cuda"):
        th.backends.cuda.matmul.allow_tf32 = True
        th.backends.cudnn.allow_tf32 = True
    cache = configure_compile_cache()
    cache_entries = sum(1 for path in cache.rglob("*") if path.is_file())
    dataset = synthetic_dataset(20_000, args.obs_dim, args.action_dim)
    results = {family: benchmark(family, args, dataset) for family in args.algos}
    emulated = machine["bf16_emulated"]
    bf16 = machine["hardware_bf16_flags"] if emulated is False else ("unknown" if emulated is None else "none")
    print(f"CPU: {machine['cpu_model']}; torch capability {machine['torch_cpu_capability']}; hardware bf16 {bf16}")
    print_report(results, args)
    if args.out is not None:
        record = {
            "command": "python benchmarks/updates_per_second.py " + " ".join(sys.argv[1:]),
            "machine": machine,
            "torch": th.__version__,
            "torch_threads": th.get_num_threads(),
            "load_average_at_end": os.getloadavg(),
            # a warm cache (files in Inductor's cache directory before the run) makes compilation a load
            "compile_cache": {"warm_at_start": cache_entries > 0, "files_at_start": cache_entries},
            "args": {k: str(v) for k, v in vars(args).items()},
            "results": results,
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
