"""Run a grid of (algorithm x task x seed x setting) and report it as the paper does.

Usage::

    python -m sb3_cfp.experiments run GRID.yml --out RESULTS_DIR [--backend local|ray] [--workers N]
                                              [--ray-address ADDRESS] [--pretrained-from DIR]
                                              [--allow-mixed-data] [--verbose 0|1]
    python -m sb3_cfp.experiments report RESULTS_DIR --out REPORT_DIR [--n-bootstrap N] [--seed S] [--allow-mixed-data]
    python -m sb3_cfp.experiments show GRID.yml            # list the runs and shared offline phases, run nothing
    python -m sb3_cfp.experiments compare A_DIR B_DIR [--field-a online] [--field-b offline] [--out FILE.md]
    python -m sb3_cfp.experiments plateau RESULTS_DIR --out DIR [--allow-mixed-data]    # offline curves
    python -m sb3_cfp.experiments overview SPEC.yml --out DIR       # one table and figure over several studies
    python -m sb3_cfp.experiments agreement VERDICTS... --study RESULTS_DIR [--o2o fql] [--cfp fql_cfp] [--out DIR]

``run`` exits with status 1 when a run failed (the others still ran), 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from sb3_cfp.cli import DefaultsHelpFormatter, add_deprecated, plain_text
from sb3_cfp.experiments.report import DEFAULT_REPS


def mixed_data_option(parser: argparse.ArgumentParser, what: str) -> None:
    """Add ``--allow-mixed-data`` to a subcommand.

    :param parser: the subcommand's parser
    :param what: what it then reports anyway
    """
    parser.add_argument("--allow-mixed-data", action="store_true", help=f"report {what}")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sb3-cfp-experiments",
        description=plain_text(__doc__),
        formatter_class=DefaultsHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name: str, text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=text, description=text, formatter_class=DefaultsHelpFormatter)

    def bootstrap_options(command_parser: argparse.ArgumentParser) -> None:
        reps = command_parser.add_argument(
            "--n-bootstrap", dest="reps", type=int, default=DEFAULT_REPS, metavar="N", help="bootstrap replications"
        )
        add_deprecated(command_parser, "--reps", reps)
        command_parser.add_argument("--seed", type=int, default=0, help="bootstrap generator seed")

    run = command("run", "run (or continue) a grid into a results directory")
    run.add_argument("grid", help="grid YAML file (see docs/experiments.md)")
    run.add_argument("--out", required=True, help="results directory (created; refused if it holds another grid)")
    run.add_argument(
        "--backend",
        choices=("local", "ray", "serial"),
        default="local",
        help="local: a process pool (default); ray: Ray tasks; serial: one job after another in this process",
    )
    run.add_argument(
        "--workers",
        type=int,
        default=None,
        help="local: processes (default: free cores); ray: CPUs of a local Ray instance (default: Ray's)",
    )
    run.add_argument(
        "--ray-address",
        default=None,
        help="address of an existing Ray cluster (e.g. 'auto' on a cluster node); default: a local Ray instance",
    )
    run.add_argument(
        "--pretrained-from",
        default=None,
        help="another results directory: its finished pretrained models with this grid's pretraining keys are "
        "copied in first, and their runs start from them",
    )
    run.add_argument(
        "--allow-mixed-data",
        action="store_true",
        help="add runs even where the grid's finished runs of the same task trained on other data files (their "
        "report then needs --allow-mixed-data too)",
    )
    verbose = run.add_argument("--verbose", type=int, choices=(0, 1), default=1, help="0: no progress lines")
    add_deprecated(run, "--quiet", verbose, nargs=0, const=0)
    report = command("report", "write the tables and plots of a results directory")
    report.add_argument("results", help="results directory")
    report.add_argument("--out", required=True, help="report directory")
    bootstrap_options(report)
    mixed_data_option(report, "runs of one task although their data files differ (by SHA-256) or were not recorded")
    compare = command("compare", "set a number of grid A's runs against the same seeds of grid B (a control), paired")
    compare.add_argument("a", help="results directory A (e.g. the study)")
    compare.add_argument("b", help="results directory B (e.g. its control)")
    fields = "offline, start, online, offline_return, online_return or online@<steps>"
    compare.add_argument("--field-a", default="online", help=f"number of A's runs: {fields}")
    compare.add_argument("--field-b", default="online", help="number of B's runs")
    compare.add_argument("--out", default=None, help="write the table (markdown) and FILE.json beside it")
    bootstrap_options(compare)
    plateau = command(
        "plateau", "the offline learning curves of a results directory (evaluation.offline_every) and plateaus"
    )
    plateau.add_argument("results", help="results directory")
    plateau.add_argument("--out", required=True, help="report directory (plateau.md, plateau.json, offline_curves.png)")
    mixed_data_option(plateau, "curves of one task although their data files differ (by SHA-256); it lists them")
    overview = command("overview", "one table and one figure over the reports and controls a spec file names")
    overview.add_argument("spec", help="overview spec (YAML: title, studies with report and control)")
    overview.add_argument("--out", required=True, help="output directory (overview.md, overview.json, overview.png)")
    agreement = command(
        "agreement",
        "per seed, the critic-mismatch verdict on a study's O2O model against whether CFP ended above O2O there",
    )
    agreement.add_argument(
        "verdicts", nargs="+", help="critic_mismatch.json files, or folders holding them (one per seed)"
    )
    agreement.add_argument("--study", required=True, help="the study's results directory")
    agreement.add_argument("--o2o", default="fql", help="the O2O method of the study")
    agreement.add_argument("--cfp", default="fql_cfp", help="the CFP method of the study")
    agreement.add_argument("--env", default=None, help="the task (default: the study's only one)")
    agreement.add_argument("--out", default=None, help="also write agreement.json and agreement.md here")
    show = command("show", "list the runs of a grid and the offline phases they share")
    show.add_argument("grid", help="grid YAML file")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status.

    :param argv: arguments (default: ``sys.argv[1:]``)
    """
    args = _parser().parse_args(argv)
    from sb3_cfp.experiments.grid import GridError, describe_runs, load_grid

    try:
        if args.command == "run":
            from sb3_cfp.experiments.runner import run_grid

            summary = run_grid(
                load_grid(args.grid),
                args.out,
                backend=args.backend,
                workers=args.workers,
                ray_address=args.ray_address,
                printer=None if args.verbose == 0 else lambda line: print(line, flush=True),
                pretrained_from=args.pretrained_from,
                allow_mixed_data=args.allow_mixed_data,
            )
            offline_failed = f", {len(summary.pretrain_failed)} failed" if summary.pretrain_failed else ""
            print(
                f"{summary.done} runs done, {summary.skipped} finished before, {len(summary.failed)} failed "
                f"({summary.pretrained} offline phases run{offline_failed}) in {summary.wall_s:.0f} s; results in "
                f"{args.out}"
            )
            for key, error in summary.pretrain_failed.items():
                print(f"failed: pretraining {key}: {error}", file=sys.stderr)
            for run_id, error in summary.failed.items():
                print(f"failed: {run_id}: {error}", file=sys.stderr)
            return 1 if summary.failed or summary.pretrain_failed else 0
        if args.command == "report":
            from sb3_cfp.experiments.report import write_report

            report = write_report(
                args.results, args.out, reps=args.reps, seed=args.seed, allow_mixed_data=args.allow_mixed_data
            )
            print(
                f"report of {len(report['tasks'])} tasks x {len(report['methods'])} methods written to {args.out} "
                f"({len(report['missing_runs'])} runs unfinished)"
            )
            if report["too_few_seeds"]:
                print(f"warning: {report['too_few_seeds']}", file=sys.stderr)
            return 0
        if args.command == "compare":
            import json
            from pathlib import Path

            from sb3_cfp.experiments.report import compare_results, compare_table, compare_too_few_seeds

            comparison = compare_results(args.a, args.b, args.field_a, args.field_b, reps=args.reps, seed=args.seed)
            table = compare_table(comparison)
            print(table)
            few = compare_too_few_seeds(comparison)
            if few:
                print(f"warning: {few}", file=sys.stderr)
            if args.out:
                out = Path(args.out)
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_text(table)
                out.with_suffix(".json").write_text(json.dumps(comparison, indent=1) + "\n")
            return 0
        if args.command == "plateau":
            from sb3_cfp.experiments.plateau import write_plateau_report

            analysis = write_plateau_report(args.results, args.out, allow_mixed_data=args.allow_mixed_data)
            print(f"offline curves of {len(analysis)} (task, method) pairs written to {args.out}")
            return 0
        if args.command == "overview":
            from sb3_cfp.experiments.overview import write_overview

            table = write_overview(args.spec, args.out)
            print(f"{len(table)} (study, method) rows written to {args.out}")
            return 0
        if args.command == "agreement":
            return _agreement(args)
        grid = load_grid(args.grid)
        print(f"{grid.name}: {describe_runs(grid.runs)}")
        groups = grid.pretrain_groups()
        shared = "" if grid.reuse_pretrained else " (reuse_pretrained: false, each run pretrains itself)"
        print(f"{len(groups)} distinct offline phases{shared}")
        for key, runs in groups.items():
            print(f"  pretrained/{key}: {len(runs)} runs")
            for run in runs:
                print(f"    {run.run_id}")
        return 0
    except (GridError, FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _agreement(args: argparse.Namespace) -> int:
    """The ``agreement`` command: prints the per-seed table and the rate, optionally writes JSON and Markdown."""
    import json
    from pathlib import Path

    from sb3_cfp.experiments.agreement import agreement, agreement_table, read_verdicts, study_successes

    verdicts = read_verdicts(args.verdicts)
    o2o = study_successes(args.study, args.o2o, args.env)
    cfp = study_successes(args.study, args.cfp, args.env)
    result = {"study": str(args.study), "o2o": args.o2o, "cfp": args.cfp, **agreement(verdicts, o2o, cfp)}
    title = f"# Critic-mismatch verdicts against {Path(args.study).name}: does {args.cfp} end above {args.o2o}?"
    table = f"{title}\n\n{agreement_table(result)}"
    print(table, end="")
    if args.out is not None:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "agreement.json").write_text(json.dumps(result, indent=1) + "\n")
        (out / "agreement.md").write_text(table)
        print(f"\nwrote {out / 'agreement.json'} and {out / 'agreement.md'}")
    return 0


def run_cli(argv: Sequence[str] | None = None) -> int:
    """:func:`main`, but a reader that closes stdout early (``... show GRID | head``) ends the command quietly with
    status 141 (128 + SIGPIPE, what a Unix tool returns there) instead of a traceback.

    :param argv: arguments (default: ``sys.argv[1:]``)
    """
    try:
        status = main(argv)
        sys.stdout.flush()
    except BrokenPipeError:
        import os

        # Python would flush stdout again at exit and fail once more; point it at /dev/null first.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    return status


if __name__ == "__main__":
    raise SystemExit(run_cli())
