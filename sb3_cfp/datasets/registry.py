"""The table of dataset sources that :func:`load_dataset` dispatches on.

Sources register themselves (:mod:`sb3_cfp.sources` does so on import, as gymnasium envs do), so this layer never
imports a source: a source is a name, a predicate on dataset names, and the loader's entry point as a
``"module:function"`` string, imported on first use. ``.npz`` files in the :class:`OfflineDataset` format are read
here directly.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from typing import Any

from sb3_cfp.datasets.core import DatasetError, OfflineDataset, load_npz


@dataclasses.dataclass(frozen=True)
class DatasetSource:
    """One source of offline data.

    :param name: the source's name (``ogbench``, ``robomimic``, ``minari``)
    :param claims: whether a dataset name belongs to this source (a cheap string test, no I/O)
    :param loader: ``"module:function"`` of the loader, called as ``function(name, **kwargs)``; with ``shard=k`` it
        must return the k-th shard only
    :param example: an example name, for the error message of an unknown name
    :param shard_counter: ``"module:function"`` returning the number of shards of a name (``function(name,
        **kwargs)``); None: the source's datasets are never sharded
    """

    name: str
    claims: Callable[[str], bool]
    loader: str
    example: str
    shard_counter: str | None = None

    def load(self, name: str, **kwargs: Any) -> OfflineDataset:
        """Import the loader and call it on ``name``.

        :param name: the dataset name
        :param kwargs: loader arguments
        """
        return _entry_point(self.loader)(name, **kwargs)

    def num_shards(self, name: str, **kwargs: Any) -> int:
        """How many shards ``name`` is stored as (1 when the source has no shards).

        :param name: the dataset name
        :param kwargs: loader arguments (the same as for :meth:`load`)
        """
        return 1 if self.shard_counter is None else int(_entry_point(self.shard_counter)(name, **kwargs))


def _entry_point(spec: str) -> Callable[..., Any]:
    module, _, function = spec.partition(":")
    return getattr(importlib.import_module(module), function)


_SOURCES: dict[str, DatasetSource] = {}


def register_source(source: DatasetSource) -> None:
    """Add a source (idempotent for the same name and loader).

    :param source: the source
    :raises ValueError: when another source already uses the name
    """
    existing = _SOURCES.get(source.name)
    if existing is not None and existing.loader != source.loader:
        raise ValueError(f"a dataset source named {source.name!r} is already registered ({existing.loader})")
    _SOURCES[source.name] = source


def registered_sources() -> tuple[DatasetSource, ...]:
    """The registered sources, in registration order."""
    return tuple(_SOURCES.values())


def find_source(name: str) -> DatasetSource | None:
    """The first registered source that claims ``name``, or None.

    :param name: a dataset name
    """
    return next((s for s in _SOURCES.values() if s.claims(name)), None)


def num_shards(name: str, **kwargs: Any) -> int:
    """How many shards a dataset name is stored as (1 for anything that is not sharded).

    :param name: a dataset name (see :func:`load_dataset`)
    :param kwargs: loader arguments
    """
    source = find_source(name) if isinstance(name, str) else None
    return 1 if source is None else source.num_shards(name, **kwargs)


def load_dataset(name: str, **kwargs: Any) -> OfflineDataset:
    """Load the offline dataset that belongs to ``name`` (an env id, a dataset id or a file path).

    :param name: a name one of the registered sources claims (an OGBench singletask id, a Robomimic id or hdf5
        path, ``minari:<dataset_id>``), or an ``.npz`` file written by :meth:`OfflineDataset.save_npz`
    :param kwargs: forwarded to the source's loader (e.g. ``dataset_dir=...``)
    :raises DatasetError: when no source recognises ``name`` or the loader fails
    """
    if not isinstance(name, str) or not name:
        raise DatasetError(f"dataset name must be a non-empty string, got {name!r}")
    source = find_source(name)
    if source is not None:
        return source.load(name, **kwargs)
    if name.endswith(".npz"):
        extra = sorted(set(kwargs) - {"name"})
        if extra:  # e.g. a model saved with its benchmark loader's dataset_kwargs, given a file to load instead
            raise DatasetError(
                f"{name!r} is an .npz file in the OfflineDataset format, whose loader takes no arguments but the name; "
                f"got {extra}. These are a benchmark loader's arguments (a saved model keeps its dataset_kwargs): "
                "load the data by their env id with them, or the file without them"
            )
        try:
            return load_npz(name, **kwargs)
        except DatasetError as err:
            if "missing required key" in str(err):
                raise DatasetError(
                    f"{err}. If {name!r} is a raw benchmark file (e.g. OGBench), load it by its env id instead (the "
                    "task decides the reward relabelling): load_dataset('<domain>-play-singletask-taskN-v0', "
                    "dataset_dir=<its folder>)"
                ) from err
            raise
    examples = ", ".join(f"{s.example!r} ({s.name})" for s in _SOURCES.values())
    raise DatasetError(
        f"no dataset loader recognises {name!r}: expected one of the sources' names, e.g. {examples}, "
        "or an .npz file in the OfflineDataset format"
    )


@dataclasses.dataclass
class DatasetRef:
    """Where an algorithm's offline data come from: a dataset name to load, or an in-memory dataset.

    It is saved with a model. An in-memory :class:`OfflineDataset` is not (``in_memory`` and its name are): loading
    such a model needs ``dataset=...`` again.

    :param name: a name :func:`load_dataset` understands (an env or dataset id, a file); None: the env id. For an
        in-memory dataset, its name (for messages only)
    :param kwargs: loader arguments (e.g. ``{"dataset_dir": "~/.ogbench/data"}``)
    :param dataset: the in-memory dataset, if any (never pickled)
    :param in_memory: the data are an in-memory dataset, not a name to load
    """

    name: str | None = None
    kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    dataset: OfflineDataset | None = None
    in_memory: bool = False

    @classmethod
    def of(cls, dataset: Any = None, kwargs: dict[str, Any] | None = None) -> DatasetRef:
        """Build from what a user passes as ``dataset=``: None, a name, an :class:`OfflineDataset` or a ref.

        :param dataset: the value
        :param kwargs: loader arguments
        :raises TypeError: for anything else
        """
        if isinstance(dataset, DatasetRef):
            return dataclasses.replace(dataset, kwargs={**dataset.kwargs, **(kwargs or {})})
        if dataset is None or isinstance(dataset, str):
            return cls(name=dataset, kwargs=dict(kwargs or {}))
        if isinstance(dataset, OfflineDataset):
            return cls(name=dataset.name, kwargs=dict(kwargs or {}), dataset=dataset, in_memory=True)
        raise TypeError(
            f"dataset must be an OfflineDataset, a dataset name understood by load_dataset, or None; got "
            f"{type(dataset).__name__}"
        )

    def resolve(self, default_name: str | None, owner: str = "the model", shard: int | None = None) -> OfflineDataset:
        """The dataset: the in-memory one, or :func:`load_dataset` of ``name`` (``default_name`` when None).

        :param default_name: the name to load when none was given (the algorithm passes its env id)
        :param owner: who needs the data, for the error message (e.g. the algorithm's class name)
        :param shard: load only this shard of a sharded dataset (None: all of it)
        :raises DatasetError: when there is nothing to load, or the data were in memory and were not restored
        """
        if self.dataset is not None:
            return self.dataset
        if self.in_memory:
            raise DatasetError(
                f"{owner} needs offline data: it was built from the in-memory dataset {self.name!r}, which is not "
                "saved with the model; pass dataset=... to load() or call model.set_dataset(...)"
            )
        name = self.name or default_name
        if name is None:
            raise DatasetError(
                f"{owner} needs offline data: pass dataset=<OfflineDataset or dataset id> (or build the model from a "
                "registered env id that has a dataset)"
            )
        if shard is not None and num_shards(name, **self.kwargs) > 1:
            return load_dataset(name, shard=shard, **self.kwargs)
        return load_dataset(name, **self.kwargs)

    def num_shards(self, default_name: str | None) -> int:
        """How many shards the referenced data are stored as (1 for an in-memory dataset).

        :param default_name: the name used when none was given
        """
        name = self.name or default_name
        return 1 if self.in_memory or name is None else num_shards(name, **self.kwargs)

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "dataset": None}
