"""Does bf16 change learning? fp32 and bf16 runs of the same offline phase, the same data, batches and noise.

Two (or more) models of one algorithm are built with the same seed (so the same initial weights, the same replay
sampler and the same noise draws, which happen outside the losses) and differ only in ``precision`` /
``compile_update``. Each runs ``--steps`` offline updates; every ``--log-every`` updates the block means of the
logged terms (BC flow loss, distillation loss, critic loss, Q-mean, ...) are recorded. The script writes a JSON with
all curves and the largest relative difference of the block means against the first setup, and a PNG with one
panel per term.

Usage (paper sizes, real data)::

    taskset -c 1 python benchmarks/precision_curves.py --algo fql --env scene-play-singletask-task1-v0 \\
        --dataset-dir data/ogbench --steps 5000 --setups fp32 bf16-compile --out benchmarks/measurements/precision

or ``--env lift-mh-low_dim --dataset data/robomimic_scripted/lift_scripted_50_seed0.hdf5`` for scripted Lift demos.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sb3_cfp import registry

SETUPS: dict[str, dict[str, Any]] = {
    "fp32": {},
    "fp32-compile": {"compile_update": True},
    "bf16": {"precision": "bf16"},
    "bf16-compile": {"precision": "bf16", "compile_update": True},
}


def run(setup: str, args: argparse.Namespace) -> dict[str, list[float]]:
    """``--steps`` offline updates of one setup; block means of every logged term."""
    th.manual_seed(0)
    np.random.seed(0)
    cls = registry.algorithm_class(args.algo)
    kwargs: dict[str, Any] = dict(
        offline_steps=args.steps,
        batch_size=args.batch,
        policy_kwargs=dict(net_arch=[args.width] * args.depth, n_critics=2),
        alpha=args.alpha,
        seed=0,
        **SETUPS[setup],
    )
    if args.dataset is not None:
        kwargs["dataset"] = args.dataset
    else:
        kwargs["dataset_kwargs"] = {"dataset_dir": args.dataset_dir}
    model = cls("MlpPolicy", args.env, **kwargs)
    model.ensure_offline_data()
    paradigm_losses = (True, True) if model.paradigm == "o2o" else (False, False)
    curves: dict[str, list[float]] = {}
    block: dict[str, list[float]] = {}
    start = time.perf_counter()
    for step in range(1, args.steps + 1):
        batch = model.replay_buffer.sample(model.batch_size, source="offline")
        info = model._gradient_step(batch, *paradigm_losses)
        for key, value in info.items():
            block.setdefault(key, []).append(float(value))
        if step % args.log_every == 0:
            for key, values in block.items():
                curves.setdefault(key, []).append(float(np.mean(values)))
            block.clear()
            rate = step / (time.perf_counter() - start)
            print(f"[{setup}] {step}/{args.steps} updates, {rate:.2f} upd/s", flush=True)
    curves["seconds"] = [time.perf_counter() - start]
    return curves


def plot(record: dict[str, Any], path: Path) -> None:
    """One panel per logged term, every setup's block means against the offline updates (PNG, 150 dpi).

    :param record: what :func:`main` writes to ``curves.json``
    :param path: the PNG to write
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves, setups = record["curves"], list(record["curves"])
    algo, env, log_every = record["args"]["algo"], record["args"]["env"], int(record["args"]["log_every"])
    base = setups[0]
    terms = [k for k in curves[base] if k != "seconds"]
    cols = 3
    rows = (len(terms) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False)
    x = np.arange(1, len(curves[base][terms[0]]) + 1) * log_every
    for ax, term in zip(axes.flat, terms):
        for setup in setups:
            ax.plot(x, curves[setup][term], label=setup, linestyle="-" if setup == base else "--")
        ax.set_title(term)
        ax.set_xlabel("offline updates")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(terms) :]:
        ax.axis("off")
    axes.flat[0].legend()
    fig.suptitle(f"{algo} on {env}: block means of {log_every} updates ({' vs '.join(setups)})")
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="fql", choices=registry.KEYS)
    parser.add_argument("--env", default="scene-play-singletask-task1-v0")
    data = parser.add_mutually_exclusive_group()
    data.add_argument("--dataset-dir", help="folder of OGBench files for --env")
    data.add_argument("--dataset", help="a dataset id or file (e.g. a Robomimic-layout hdf5 for a lift-* env)")
    parser.add_argument("--setups", nargs="+", default=["fp32", "bf16-compile"], choices=list(SETUPS))
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--log-every", type=int, default=250)
    parser.add_argument("--width", type=int, default=512)
    parser.add_argument("--depth", type=int, default=4)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--alpha", type=float, default=300.0)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, required=True, help="output folder (curves.json, curves.png)")
    parser.add_argument("--replot", action="store_true", help="only redraw curves.png from the folder's curves.json")
    args = parser.parse_args()
    if args.replot:
        plot(json.loads((args.out / "curves.json").read_text()), args.out / "curves.png")
        return
    if args.dataset_dir is None and args.dataset is None:
        parser.error("one of the arguments --dataset-dir --dataset is required")
    th.set_num_threads(args.threads)
    curves = {setup: run(setup, args) for setup in args.setups}
    base = args.setups[0]
    terms = [k for k in curves[base] if k != "seconds"]
    differences = {}
    for setup in args.setups[1:]:
        differences[setup] = {
            term: float(
                np.max(np.abs(np.array(curves[setup][term]) - np.array(curves[base][term])))
                / max(float(np.max(np.abs(curves[base][term]))), 1e-12)
            )
            for term in terms
        }
    args.out.mkdir(parents=True, exist_ok=True)
    record = {
        "args": {k: str(v) for k, v in vars(args).items()},
        "curves": curves,
        "max_relative_difference": differences,
    }
    (args.out / "curves.json").write_text(json.dumps(record, indent=2))
    plot(record, args.out / "curves.png")
    print(json.dumps(differences, indent=2))


if __name__ == "__main__":
    main()
