"""Command line: ``python -m sb3_cfp.diagnostics critic-mismatch MODEL.zip --env ID --eval-episodes N``.

Prints the metric table and the verdict, and writes ``critic_mismatch.json`` and ``critic_mismatch.png`` into
``--out``. ``reset-critic MODEL.zip --env ID --warmup-steps N`` measures the model with its critic kept and after
the CFP route from the same file (a fresh critic and the warm-up), and writes ``critic_reset.json``. Exit status 0
on success, 2 on bad input (with the reason on stderr).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from sb3_cfp.cli import DefaultsHelpFormatter, add_deprecated, plain_text


def _load_model(path: str | Path, algo: str | None = None, env: Any = None, **kwargs: Any) -> Any:
    """Load a saved model with the class that saved it (:func:`sb3_cfp.load`); ``algo``, if given, must agree.

    :param path: the zip file
    :param algo: RL Zoo key (``fql``, ``qcfql_cfp``, ...), checked against the file's class; None: no check
    :param env: optional env passed to ``load``
    :param kwargs: other ``load`` arguments (e.g. ``dataset=...``)
    :raises ValueError: for a missing file, an unknown key, a file of another class or not an sb3-cfp file
    """
    import sb3_cfp
    from sb3_cfp import registry
    from sb3_cfp.common.checkpoints import checkpoint_class_name

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {str(path)!r} does not exist")
    saved = checkpoint_class_name(path)  # a CheckpointError is a ValueError
    if algo is not None and registry.entry(algo).class_name != saved:
        raise ValueError(f"{str(path)!r} was saved by {saved}, not {registry.entry(algo).class_name}")
    return sb3_cfp.load(path, env=env, **kwargs)


def build_parser() -> argparse.ArgumentParser:
    """The CLI's argument parser."""
    parser = argparse.ArgumentParser(
        prog="sb3-cfp-diagnostics", description=plain_text(__doc__), formatter_class=DefaultsHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    cm = sub.add_parser(
        "critic-mismatch",
        help="compare a saved model's critic with Monte-Carlo returns of its policy",
        description="Roll the model's policy out and compare its critic with the returns (docs/diagnostics.md).",
        formatter_class=DefaultsHelpFormatter,
    )
    cm.add_argument("model", type=Path, help="saved model (.zip)")
    cm.add_argument("--env", required=True, help="gymnasium env id the model acts in")
    add_deprecated(
        cm, "--episodes", cm.add_argument("--eval-episodes", type=int, default=20, help="episodes to roll out")
    )
    cm.add_argument("--seed", type=int, default=0, help="seed of env, policy noise and bootstrap")
    cm.add_argument("--out", type=Path, default=Path("results/diagnostics"), help="output folder")
    cm.add_argument(
        "--algo", default=None, help="RL Zoo key of the variant, checked against the file (default: the file's class)"
    )
    cm.add_argument("--tail-tol", type=float, default=0.05, help="truncation rule: gamma^remaining <= this")
    cm.add_argument("--min-remaining", type=int, default=None, help="truncation rule in steps (overrides)")
    cm.add_argument(
        "--reference-steps", type=int, default=0, help="also measure a fresh critic after N TD updates on D"
    )
    cm.add_argument(
        "--dataset",
        default=None,
        help="offline dataset id/path for --reference-steps (default: the model's, else the dataset of --env)",
    )
    add_deprecated(
        cm, "--bootstrap", cm.add_argument("--n-bootstrap", type=int, default=1000, help="episode resamples")
    )
    cm.add_argument("--device", default="auto", help="torch device")
    rc = sub.add_parser(
        "reset-critic",
        help="measure a saved model with its critic kept and after a fresh critic + warm-up (the CFP route)",
        description="Where O2O and CFP fine-tuning would start from one saved model (docs/diagnostics.md).",
        formatter_class=DefaultsHelpFormatter,
    )
    rc.add_argument("model", type=Path, help="saved model with a trained critic (.zip), e.g. an O2O model")
    rc.add_argument("--env", required=True, help="gymnasium env id the model acts in")
    rc.add_argument("--warmup-steps", type=int, required=True, help="warm-up updates of the fresh critic")
    rc.add_argument("--no-warmup-q-loss", action="store_true", help="warm up without the actor's Q-loss")
    add_deprecated(
        rc, "--episodes", rc.add_argument("--eval-episodes", type=int, default=20, help="episodes per route")
    )
    rc.add_argument("--seed", type=int, default=0, help="seed of env, policy noise, bootstrap")
    rc.add_argument("--dataset", default=None, help="offline dataset id/path (default: the one the model names)")
    rc.add_argument("--out", type=Path, default=Path("results/diagnostics"), help="output folder")
    rc.add_argument("--tail-tol", type=float, default=0.05, help="truncation rule: gamma^remaining <= this")
    rc.add_argument("--min-remaining", type=int, default=None, help="truncation rule in steps (overrides)")
    add_deprecated(
        rc, "--bootstrap", rc.add_argument("--n-bootstrap", type=int, default=1000, help="episode resamples")
    )
    rc.add_argument("--device", default="auto", help="torch device")
    tv = sub.add_parser(
        "toy-validation",
        help="validate the diagnostic on the toy MDP against the exact errors",
        description="Diagnostic vs exact errors of the O2O and CFP critics of the toy MDP (docs/diagnostics.md).",
        formatter_class=DefaultsHelpFormatter,
    )
    tv.add_argument("--seeds", type=int, default=5, help="toy seeds 0..n-1")
    episodes = tv.add_argument("--eval-episodes", type=int, default=200, help="diagnostic episodes per seed")
    add_deprecated(tv, "--episodes", episodes)
    tv.add_argument("--max-length", type=int, default=200, help="diagnostic episode cap")
    tv.add_argument(
        "--config",
        choices=["validation", "paper-start", "paper-final"],
        default="validation",
        help="toy settings: the test's reduced ones, or the paper's with 0 / 500 online updates",
    )
    tv.add_argument("--coverage", type=int, default=0, help="also repeat the diagnostic N times on seed 0's critics")
    tv.add_argument(
        "--coverage-episodes", type=int, nargs="+", default=[50], help="episodes per coverage repetition (several ok)"
    )
    tv.add_argument("--interval", choices=["bca", "percentile"], default="bca", help="CI method of the coverage runs")
    tv.add_argument("--out", type=Path, default=None, help="write the record as JSON to this file")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line.

    :param argv: arguments (default ``sys.argv[1:]``)
    :return: exit status
    """
    args = build_parser().parse_args(argv)
    import torch

    from sb3_cfp.diagnostics.mismatch import critic_mismatch

    torch.set_num_threads(1)
    if args.command == "toy-validation":
        return _toy_validation(args)
    if args.command == "reset-critic":
        return _reset_critic(args)
    try:
        kwargs: dict[str, Any] = {"device": args.device}
        if args.dataset is not None:
            kwargs["dataset"] = args.dataset
        model = _load_model(args.model, args.algo, **kwargs)
        if args.reference_steps and args.dataset is None and model.offline_data.name is None and model.env_id is None:
            # a model saved by a runner that built its env itself names no dataset: the task's own is the default
            model.set_dataset(args.env)
        result = critic_mismatch(
            model,
            args.env,
            n_episodes=args.eval_episodes,
            seed=args.seed,
            tail_tol=args.tail_tol,
            min_remaining=args.min_remaining,
            reference_steps=args.reference_steps,
            n_bootstrap=args.n_bootstrap,
        )
    except (ValueError, TypeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(result.summary())
    json_path = result.save_json(args.out / "critic_mismatch.json")
    png_path = result.plot(args.out / "critic_mismatch.png")
    print(f"\nwrote {json_path} and {png_path}")
    return 0


def _reset_critic(args: argparse.Namespace) -> int:
    """The ``reset-critic`` command: prints the kept-vs-reset table, writes ``critic_reset.json``."""
    from sb3_cfp.diagnostics.reset import compare_critic_reset

    try:
        kwargs: dict[str, Any] = {} if args.dataset is None else {"dataset": args.dataset}
        comparison = compare_critic_reset(
            args.model,
            args.env,
            warmup_steps=args.warmup_steps,
            n_episodes=args.eval_episodes,
            seed=args.seed,
            warmup_q_loss=not args.no_warmup_q_loss,
            tail_tol=args.tail_tol,
            min_remaining=args.min_remaining,
            n_bootstrap=args.n_bootstrap,
            device=args.device,
            **kwargs,
        )
    except (ValueError, TypeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(comparison.summary())
    path = comparison.save_json(args.out / "critic_reset.json")
    print(f"\nwrote {path}")
    return 0


def _toy_validation(args: argparse.Namespace) -> int:
    """The ``toy-validation`` command: prints one line per seed and critic, optionally writes JSON."""
    import dataclasses
    import json

    from sb3_cfp.diagnostics.core import recommend
    from sb3_cfp.diagnostics.toy import VALIDATION_CONFIG, coverage, toy_validation
    from sb3_cfp.toy.experiment import ToyConfig
    from sb3_cfp.toy.mdp import PAPER_MDP

    config = {
        "validation": VALIDATION_CONFIG,
        "paper-start": dataclasses.replace(ToyConfig(), online_updates=0),
        "paper-final": ToyConfig(),
    }[args.config]
    record: dict[str, Any] = {"config": dataclasses.asdict(config), "seeds": []}
    first = None
    for seed in range(args.seeds):
        validation, result = toy_validation(
            config, seed, args.eval_episodes, args.max_length, diagnostic_seed=1000 + seed
        )
        first = first or (validation, result)
        row: dict[str, Any] = {"seed": seed, "rmse_all_edges": validation.rmse_all_edges, "critics": {}}
        for name in validation.table.estimates:
            est = validation.table.estimates[name]
            row["critics"][name] = {"exact": validation.exact[name], **{m: est[m].to_dict() for m in est}}
            b, mse = est["bias"], est["mse"]
            print(
                f"seed {seed} {name}: bias MC {b.value:.3f} [{b.low:.3f}, {b.high:.3f}] exact "
                f"{validation.exact[name]['bias_vs_q_pi']:.3f}; MSE to G MC {mse.value:.2f} [{mse.low:.2f}, "
                f"{mse.high:.2f}] exact {validation.exact[name]['mse_to_returns']:.2f}; Spearman "
                f"{est['spearman'].value:.3f}; RMSE all edges {validation.rmse_all_edges[name]:.3f}"
            )
        row["gap_mse"] = {}
        for key, gaps in validation.table.gaps.items():
            a, b = key.split(" - ")
            gap = gaps["mse"]
            exact_gap = validation.exact[a]["mse_vs_q_pi"] - validation.exact[b]["mse_vs_q_pi"]
            verdict = recommend(validation.table, a, b).verdict
            row["gap_mse"][key] = {**gap.to_dict(), "exact": exact_gap, "verdict": verdict}
            print(
                f"seed {seed} MSE gap {key}: MC {gap.value:.2f} [{gap.low:.2f}, {gap.high:.2f}] exact {exact_gap:.2f};"
                f" rule with reference {b}: {verdict}"
            )
        record["seeds"].append(row)
    if args.coverage and first is not None:
        validation, result = first
        critics = {"o2o": result.o2o.q, "cfp": result.cfp.q}  # coverage compares exactly these two
        record["coverage"] = []
        for n_eps in args.coverage_episodes:
            cov = coverage(
                PAPER_MDP,
                result.pi_hat_on,
                result.q_pi_on,
                critics,
                args.coverage,
                n_eps,
                args.max_length,
                interval=args.interval,
            )
            record["coverage"].append({"reps": args.coverage, "episodes": n_eps, "interval": args.interval, **cov})
            text = ", ".join(f"{k} {v:.3f}" for k, v in cov.items())
            print(f"coverage ({args.interval}) over {args.coverage} repetitions of {n_eps} episodes: {text}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
