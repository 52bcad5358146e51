"""Wall time of a CFP warm-up (fresh critic, actor + critic updates on the offline data) at paper sizes.

The paper reports about 30 s for a 10k-step warm-up on an A800 GPU. Synthetic data of the OGBench sizes; the
offline chunks live on the device (``offline_on_device``), so the loop does no host work per batch.

Usage::

    python benchmarks/warmup_time.py --device cuda --steps 10000 --out gpu_warmup.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch as th

sys.path.insert(0, str(Path(__file__).resolve().parent))
from updates_per_second import ShapeEnv, synthetic_dataset  # noqa: E402

from sb3_cfp import registry  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", default="fql_cfp", choices=[k for k in registry.KEYS if k.endswith("_cfp")])
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--precision", default="fp32", choices=["fp32", "bf16"])
    parser.add_argument("--compile", action="store_true", help="compile_update=True (the compile time is excluded)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    kwargs = dict(
        dataset=synthetic_dataset(100_000, 40, 5),
        offline_steps=0,
        warmup_steps=args.steps,
        policy_kwargs=dict(net_arch=[512] * 4, n_critics=2),
        replay_buffer_kwargs=dict(offline_on_device=True),
        precision=args.precision,
        compile_update=args.compile,
        device=args.device,
        seed=0,
    )
    if registry.entry(args.algo).family != "fql":
        kwargs["horizon"] = 5
    model = registry.algorithm_class(args.algo)("MlpPolicy", ShapeEnv(40, 5), **kwargs)
    model.reset_critic_and_warmup(steps=3)  # first updates: compilation, allocator warm-up
    if args.device.startswith("cuda"):
        th.cuda.synchronize()
    start = time.perf_counter()
    model.reset_critic_and_warmup()
    if args.device.startswith("cuda"):
        th.cuda.synchronize()
    seconds = time.perf_counter() - start
    updates = model.warmup_updates - 3
    print(f"{args.algo} warm-up: {updates} updates in {seconds:.1f} s ({updates / seconds:.1f} upd/s) on {args.device}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        record = {"args": {k: str(v) for k, v in vars(args).items()}, "updates": updates, "seconds": seconds}
        args.out.write_text(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
