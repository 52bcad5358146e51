"""RL Zoo integration: algorithm registration, Optuna samplers, the paper's tables and the Zoo configs.

``python -m sb3_cfp.train`` / ``python -m sb3_cfp.enjoy`` are RL Zoo's own ``train`` / ``enjoy`` with the eight
variants registered (see ``docs/zoo.md``). To use them from your own script::

    from sb3_cfp.zoo import register_zoo

    register_zoo()  # rl_zoo3.ALGOS["fql_cfp"] is FQL_CFP, and -optimize knows its sampler

Importing this package imports neither rl_zoo3 nor optuna; :func:`register_zoo` does.
"""

from __future__ import annotations

from sb3_cfp.zoo.tables import PAPER_TASKS, paper_hyperparams, zoo_config

__all__ = ["PAPER_TASKS", "paper_hyperparams", "register_zoo", "zoo_config"]


def register_zoo() -> None:
    """Register the eight variants in ``rl_zoo3.ALGOS`` and their Optuna samplers / converters (idempotent).

    The keys are those of :data:`sb3_cfp.registry.KEYS`: ``fql``, ``fql_cfp``, ``qc``, ``qc_cfp``, ``qcfql``,
    ``qcfql_cfp``, ``qcfql_nstep``, ``qcfql_nstep_cfp``. Importing :mod:`sb3_cfp` also registers the env ids.
    """
    import rl_zoo3.hyperparams_opt as zoo_opt
    from rl_zoo3.utils import ALGOS

    from sb3_cfp import registry
    from sb3_cfp.zoo.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

    ALGOS.update(registry.algorithms())
    zoo_opt.HYPERPARAMS_SAMPLER.update(HYPERPARAMS_SAMPLER)
    zoo_opt.HYPERPARAMS_CONVERTER.update(HYPERPARAMS_CONVERTER)
