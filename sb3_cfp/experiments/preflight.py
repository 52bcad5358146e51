"""Pre-flight: before a grid starts a worker, every env it needs is made and every dataset loaded and checked.

A grid whose data are missing would otherwise start its workers, and each of them would fail in turn after loading
its libraries. Pre-flight does what a job does first, once per distinct (env, dataset) pair of the jobs to run:
``gymnasium.make`` of the env id with its ``env_kwargs``, then the dataset the model will load (``dataset`` or the
env id, with ``dataset_kwargs``; shard 0 when the run rotates shards) checked against the env's spaces. Every
problem is collected, and one :class:`PreflightError` names them all: a missing file with the command that
generates it (the sources' own messages), an env that cannot be made, data that do not fit the env. It also
returns the data files each pair reads, which the jobs record with their SHA-256 and size.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from sb3_cfp.experiments.grid import GridError, Problems, RunConfig, canonical_json


class PreflightError(GridError):
    """A grid that cannot start: an env that cannot be made, or data that are missing or do not fit the env."""


def data_source(run: RunConfig) -> dict[str, Any]:
    """What a run's model loads as offline data: the dataset name (the env id by default), the loader's arguments
    and the shard loaded first (0 when ``offline_shard_interval`` rotates shards, else None: all of it).

    :param run: a run of the grid
    """
    return {
        "env_id": run.env_id,
        "env_kwargs": run.env_kwargs,
        "dataset": run.kwargs.get("dataset") or run.env_id,
        "dataset_kwargs": run.kwargs.get("dataset_kwargs") or {},
        "shard": 0 if run.kwargs.get("offline_shard_interval") else None,
    }


def data_key(run: RunConfig) -> str:
    """The canonical JSON of :func:`data_source`: runs with equal keys make the same env and load the same data.

    :param run: a run of the grid
    """
    return canonical_json(data_source(run))


def _check_one(source: dict[str, Any]) -> list[str]:
    """Make the env and load the data of one :func:`data_source`; the data files read."""
    import gymnasium as gym

    import sb3_cfp  # noqa: F401  (registers the env ids and the data sources)
    from sb3_cfp.datasets import check_spaces, load_dataset
    from sb3_cfp.datasets.provenance import data_files
    from sb3_cfp.datasets.registry import num_shards

    where = f"envs: {source['env_id']!r}"
    try:
        env = gym.make(source["env_id"], **source["env_kwargs"])
    except Exception as exc:  # any failure is reported with the others
        raise GridError(
            f"{where} with env_kwargs {source['env_kwargs']} cannot be made: {type(exc).__name__}: {exc}"
        ) from exc
    try:
        name, kwargs = source["dataset"], dict(source["dataset_kwargs"])
        if source["shard"] is not None and num_shards(name, **kwargs) > 1:
            kwargs["shard"] = source["shard"]
        dataset = load_dataset(name, **kwargs)
        check_spaces(dataset, env.observation_space, env.action_space)
    except Exception as exc:  # the loaders' messages name the missing file and the command that generates it
        raise GridError(f"{where}: its dataset {source['dataset']!r}: {type(exc).__name__}: {exc}") from exc
    finally:
        env.close()
    return [str(path) for path in data_files(dataset)]


def check_runs(runs: Iterable[RunConfig], origin: str) -> dict[str, list[str]]:
    """Make every env and load every dataset the runs need, once per distinct :func:`data_key`.

    :param runs: the runs about to start
    :param origin: how the message names the grid
    :return: data key -> the data files read
    :raises PreflightError: listing every problem found
    """
    problems = Problems()
    files: dict[str, list[str]] = {}
    for run in runs:
        key = data_key(run)
        if key not in files:
            files[key] = problems.check(_check_one, data_source(run), default=[])
    try:
        problems.raise_if_any(f"{origin}, pre-flight (nothing was started)")
    except GridError as exc:
        raise PreflightError(str(exc), exc.problems) from None
    return files
