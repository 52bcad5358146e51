"""The one table of the eight algorithms: RL Zoo key, class name, module, family and paradigm.

Everything that looks an algorithm up by key (``sb3_cfp.ALGORITHMS``, the RL Zoo registration, the configs, the
experiments layer) reads this table. It imports no algorithm until one is asked for, so it is cheap to import.
"""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any

PARADIGMS: tuple[str, ...] = ("o2o", "cfp")
"""Conventional offline-to-online, and Critic-Free Pretraining."""


@dataclasses.dataclass(frozen=True)
class AlgorithmEntry:
    """One of the eight variants.

    :param family: the base algorithm: ``fql``, ``qc``, ``qcfql`` or ``qcfql_nstep``
    :param paradigm: ``o2o`` or ``cfp``
    :param class_name: the class, e.g. ``FQL_CFP``
    :param title: how the paper names the base algorithm, e.g. ``QCFQL-nstep``
    """

    family: str
    paradigm: str
    class_name: str
    title: str

    @property
    def key(self) -> str:
        """The RL Zoo key, lower case: the family, plus ``_cfp`` for CFP (``fql``, ``fql_cfp``, ...)."""
        return self.family if self.paradigm == "o2o" else f"{self.family}_cfp"

    @property
    def module(self) -> str:
        """The package that defines the class (``sb3_cfp.fql``, ...)."""
        return f"sb3_cfp.{self.family}"

    def load(self) -> type[Any]:
        """Import and return the class."""
        return getattr(importlib.import_module(self.module), self.class_name)


_FAMILIES: tuple[tuple[str, str, str], ...] = (
    ("fql", "FQL", "FQL"),
    ("qc", "QC", "QC"),
    ("qcfql", "QCFQL", "QCFQL"),
    ("qcfql_nstep", "QCFQLNStep", "QCFQL-nstep"),
)

ENTRIES: tuple[AlgorithmEntry, ...] = tuple(
    AlgorithmEntry(family, paradigm, base if paradigm == "o2o" else f"{base}_CFP", title)
    for family, base, title in _FAMILIES
    for paradigm in PARADIGMS
)
"""The eight variants: each family in the O2O and the CFP paradigm."""

KEYS: tuple[str, ...] = tuple(entry.key for entry in ENTRIES)
"""RL Zoo keys of the eight variants."""

FAMILIES: tuple[str, ...] = tuple(family for family, _, _ in _FAMILIES)

_BY_KEY = {entry.key: entry for entry in ENTRIES}
_BY_CLASS_NAME = {entry.class_name: entry for entry in ENTRIES}


def entry(key: str) -> AlgorithmEntry:
    """The entry of an RL Zoo key.

    :param key: e.g. ``fql_cfp``
    :raises ValueError: naming the valid keys
    """
    try:
        return _BY_KEY[key]
    except (KeyError, TypeError):
        raise ValueError(f"unknown algorithm {key!r}; expected one of {list(KEYS)}") from None


def entry_of_class(class_name: str) -> AlgorithmEntry | None:
    """The entry of a class name (``FQL_CFP``), or None if it is not one of the eight.

    :param class_name: a class name
    """
    return _BY_CLASS_NAME.get(class_name)


def sibling(key: str, paradigm: str) -> AlgorithmEntry:
    """The same family in another paradigm (``sibling("fql", "cfp")`` is ``fql_cfp``).

    :param key: an RL Zoo key
    :param paradigm: ``o2o`` or ``cfp``
    """
    if paradigm not in PARADIGMS:
        raise ValueError(f"paradigm must be one of {PARADIGMS}, got {paradigm!r}")
    family = entry(key).family
    return _BY_KEY[family if paradigm == "o2o" else f"{family}_cfp"]


def algorithm_class(key: str) -> type[Any]:
    """The class of an RL Zoo key (imported on first use).

    :param key: e.g. ``qcfql_nstep_cfp``
    """
    return entry(key).load()


def algorithms() -> dict[str, type[Any]]:
    """Every RL Zoo key -> class (imports the four algorithm packages)."""
    return {e.key: e.load() for e in ENTRIES}
