"""RL Zoo's ``enjoy`` with the sb3-cfp algorithms and env ids registered.

Example::

    python -m sb3_cfp.enjoy --algo qcfql_cfp --env cube-triple-play-singletask-task4-v0 -f logs \\
        --no-render -n 5000

Every flag of ``python -m rl_zoo3.enjoy`` works (``--exp-id``, ``--load-best``, ``--load-checkpoint``,
``--load-last-checkpoint``, ``-n``, ``--seed``, ...). Two notes for the flow algorithms:

- RL Zoo's ``enjoy`` acts deterministically unless ``--stochastic`` is given; the paper's protocol is stochastic,
  so pass ``--stochastic`` to see the policy as it was evaluated;
- pass ``--no-render`` on a machine without a display (otherwise the env is built with ``render_mode="human"``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> None:
    """Run RL Zoo's ``enjoy()`` with sb3-cfp registered.

    :param argv: arguments without the program name (default: ``sys.argv[1:]``)
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if "-h" in args or "--help" in args:  # answered without importing RL Zoo (torch, SB3, optuna)
        from sb3_cfp import registry
        from sb3_cfp.cli import plain_text
        from sb3_cfp.zoo.help import zoo_help_parser

        zoo_help_parser("enjoy", "sb3-cfp-enjoy", plain_text(__doc__), algos=registry.KEYS).print_help()
        return
    from sb3_cfp.zoo import register_zoo

    register_zoo()
    import rl_zoo3.enjoy as zoo_enjoy

    saved_argv = sys.argv
    sys.argv = [saved_argv[0] if saved_argv else "sb3_cfp.enjoy", *args]
    try:
        zoo_enjoy.enjoy()
    finally:
        sys.argv = saved_argv


if __name__ == "__main__":
    main()
