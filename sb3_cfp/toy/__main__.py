"""Command line of the toy example: ``python -m sb3_cfp.toy --seeds 5 --out results/toy``.

Runs :func:`sb3_cfp.toy.experiment.run_seed` for seeds 0..n-1 (single-threaded torch), prints progress, and writes
``toy_results.json``, ``rmse_curves.png``, ``q_heatmaps.png`` and ``mdp_graph.png`` into ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import torch

from sb3_cfp.common.atomic import write_json
from sb3_cfp.toy.experiment import QUICK_CONFIG, ToyConfig, format_summary, results_to_json, run_seed
from sb3_cfp.toy.mdp import PAPER_MDP
from sb3_cfp.toy.plots import plot_mdp_graph, plot_q_heatmaps, plot_rmse_curves


def build_parser() -> argparse.ArgumentParser:
    """The CLI's argument parser.

    :return: the parser
    """
    parser = argparse.ArgumentParser(
        prog="python -m sb3_cfp.toy",
        description="CFP toy MDP (paper appendix 'Toy Example'): O2O versus CFP critic error on a 16-state MDP.",
    )
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds, run as 0..n-1 (default 5)")
    parser.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    parser.add_argument("--out", type=Path, default=Path("results/toy"), help="output folder (default results/toy)")
    parser.add_argument("--quick", action="store_true", help="reduced episodes and updates (smoke test, seconds)")
    parser.add_argument(
        "--offline-flow-updates",
        type=int,
        default=None,
        help="flow updates on D_off giving pi_hat_off (default: 500, the table's 'Offline updates')",
    )
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads (default 1)")
    parser.add_argument("--no-plots", action="store_true", help="write the JSON only")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the experiment and write its outputs.

    :param argv: arguments (default: ``sys.argv[1:]``)
    :return: exit status
    """
    args = build_parser().parse_args(argv)
    if args.seeds < 1:
        raise SystemExit("--seeds must be >= 1")
    torch.set_num_threads(args.threads)
    config = QUICK_CONFIG if args.quick else ToyConfig()
    if args.offline_flow_updates is not None:
        config = dataclasses.replace(config, offline_flow_updates=args.offline_flow_updates)
    start = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[{time.perf_counter() - start:7.1f}s] {message}", flush=True)

    results = []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        results.append(run_seed(config, seed, PAPER_MDP, progress))
        progress(f"seed {seed} done in {results[-1].seconds:.1f} s")
    seconds = time.perf_counter() - start
    record = results_to_json(config, results, seconds, PAPER_MDP)
    out: Path = args.out
    write_json(out / "toy_results.json", record, indent=1, allow_nan=False)  # NaN-free: only valid edges are kept
    if not args.no_plots:
        rmse = {name: np.asarray(record["rmse"][name]) for name in ("o2o", "cfp")}
        plot_rmse_curves(record["steps"], rmse, out / "rmse_curves.png")
        first = results[0]
        plot_q_heatmaps(first.q_pi_off, first.q_pi_on, first.o2o.q, first.cfp.q, out / "q_heatmaps.png", first.seed)
        plot_mdp_graph(PAPER_MDP, out / "mdp_graph.png")
    progress(f"wrote {out}")
    print(format_summary(record["summary"], seconds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
