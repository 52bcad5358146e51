"""RL Zoo's ``train`` with the sb3-cfp algorithms and env ids registered.

Example (one cell of the paper's tables; see ``docs/zoo.md`` for all eight variants)::

    python -m sb3_cfp.train --algo qcfql_cfp --env cube-triple-play-singletask-task4-v0 \\
        --conf-file zoo_configs/qcfql_cfp.yml --seed 0

Every flag of ``python -m rl_zoo3.train`` works unchanged (``--eval-freq``, ``--eval-episodes``, ``--save-freq``,
``--save-replay-buffer``, ``-n``, ``--seed``, ``-i``, ``--vec-env``, ``-P``, ``-optimize``, ``-params``, ...).
For the eight variants, three defaults differ from RL Zoo's, and an explicit flag overrides each:

- ``--eval-freq 100000 --eval-episodes 50``: the paper's protocol (success rate over 50 stochastic episodes every
  100k online env steps; the evaluation callback of these runs acts stochastically);
- ``--conf-file <package>/zoo_configs/<algo>.yml``, the configs installed with sb3-cfp (RL Zoo would look for
  ``rl_zoo3/hyperparams/<algo>.yml``, which does not exist for these algorithms).

``-n N`` scales every phase of the entry by ``N / n_timesteps`` (offline, warm-up, ``learning_starts``), and a run
whose online phase would make no update is refused (``docs/zoo.md``, "Budgets").

The run uses :class:`~sb3_cfp.zoo.exp_manager.FlowExperimentManager`: offline / warm-up checkpoints every
``--save-freq`` updates, ``progress.csv`` in the run directory, and ``-i`` resuming the phase it stopped in.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from sb3_cfp import registry
from sb3_cfp.cli import plain_text
from sb3_cfp.zoo.configs import default_config_dir

PAPER_EVAL_FREQ = 100_000
"""Online env steps between evaluations (the references' ``--eval_interval``)."""

PAPER_EVAL_EPISODES = 50
"""Episodes per evaluation (the references' ``--eval_episodes``)."""


def _selected_algo(args: Sequence[str]) -> str | None:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default=None)
    known, _ = parser.parse_known_args(list(args))
    return known.algo


def with_flow_defaults(args: Sequence[str]) -> list[str]:
    """Prepend the paper's evaluation protocol and the default config file for an sb3-cfp ``--algo``.

    Defaults go first, so that a flag given on the command line (argparse keeps the last value) wins.

    :param args: command line arguments without the program name
    :return: the arguments RL Zoo's parser receives
    """
    args = list(args)
    algo = _selected_algo(args)
    if algo not in registry.KEYS:
        return args
    defaults = ["--eval-freq", str(PAPER_EVAL_FREQ), "--eval-episodes", str(PAPER_EVAL_EPISODES)]
    config = default_config_dir() / f"{algo}.yml"
    if config.is_file():
        defaults += ["--conf-file", str(config)]
    return defaults + args


def wants_help(args: Sequence[str]) -> bool:
    """Whether the command line asks for ``-h`` / ``--help`` (answered without importing RL Zoo).

    :param args: command line arguments without the program name
    """
    return "-h" in args or "--help" in args


def print_help(prog: str = "sb3-cfp-train") -> None:
    """Print RL Zoo's ``train`` flags with sb3-cfp's defaults, without importing RL Zoo (:mod:`sb3_cfp.zoo.help`).

    :param prog: the program name shown
    """
    from sb3_cfp.zoo.help import zoo_help_parser

    defaults = {
        "eval_freq": PAPER_EVAL_FREQ,
        "eval_episodes": PAPER_EVAL_EPISODES,
        "conf_file": str(default_config_dir() / "<algo>.yml"),
    }
    zoo_help_parser("train", prog, plain_text(__doc__), defaults, registry.KEYS).print_help()


def main(argv: Sequence[str] | None = None) -> None:
    """Run RL Zoo's ``train()`` with sb3-cfp registered.

    :param argv: arguments without the program name (default: ``sys.argv[1:]``)
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if wants_help(args):
        print_help()
        return
    from sb3_cfp.zoo import register_zoo

    register_zoo()
    import rl_zoo3.train as zoo_train

    from sb3_cfp.zoo.budget import BudgetError
    from sb3_cfp.zoo.exp_manager import FlowExperimentManager

    args = with_flow_defaults(args)
    saved_argv, saved_manager = sys.argv, zoo_train.ExperimentManager
    sys.argv = [saved_argv[0] if saved_argv else "sb3_cfp.train", *args]
    zoo_train.ExperimentManager = FlowExperimentManager  # type: ignore[misc]
    try:
        zoo_train.train()
    except BudgetError as exc:
        raise SystemExit(f"error: {exc}") from None
    finally:
        sys.argv = saved_argv
        zoo_train.ExperimentManager = saved_manager  # type: ignore[misc]


if __name__ == "__main__":
    main()
