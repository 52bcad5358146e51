"""The data sources, one package each, with the same module names: ``facts``, ``env``, ``load`` (and ``generate``).

==========  =========================================================  ==========================================
source      names it serves (:func:`sb3_cfp.datasets.load_dataset`)    generator
==========  =========================================================  ==========================================
ogbench     ``<domain>-play-singletask-task<N>-v0``                    ``python -m sb3_cfp.sources.ogbench``
robomimic   ``<task>-<type>-low_dim``, ``*.hdf5``                      ``python -m sb3_cfp.sources.robomimic``
minari      ``minari:<dataset_id>``                                    (Minari's own tools)
==========  =========================================================  ==========================================

Importing this package (``import sb3_cfp`` does) registers each source's loader with :mod:`sb3_cfp.datasets` and
its env ids with gymnasium. It is cheap: the facts modules import no simulator, and loaders and env factories are
registered as string entry points.
"""

from __future__ import annotations

from sb3_cfp.datasets.registry import DatasetSource, register_source
from sb3_cfp.sources.minari import facts as minari_facts
from sb3_cfp.sources.ogbench import env as ogbench_env
from sb3_cfp.sources.ogbench import facts as ogbench_facts
from sb3_cfp.sources.robomimic import env as robomimic_env
from sb3_cfp.sources.robomimic import facts as robomimic_facts

SOURCES: tuple[DatasetSource, ...] = (
    DatasetSource(
        "minari", minari_facts.claims, "sb3_cfp.sources.minari.load:load_minari", "minari:D4RL/door/human-v2"
    ),
    DatasetSource(
        "robomimic", robomimic_facts.claims, "sb3_cfp.sources.robomimic.load:load_robomimic", "lift-mh-low_dim"
    ),
    DatasetSource(
        "ogbench",
        ogbench_facts.claims,
        "sb3_cfp.sources.ogbench.load:load_ogbench",
        "cube-double-play-singletask-task2-v0",
    ),
)
"""Every source, in dispatch order (the first whose ``claims`` accepts a name loads it)."""


def register() -> None:
    """Register the sources' loaders and env ids (idempotent)."""
    for source in SOURCES:
        register_source(source)
    ogbench_env.register_envs()
    robomimic_env.register_envs()


register()

__all__ = ["SOURCES", "register"]
