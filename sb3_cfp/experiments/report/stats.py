"""The report's bootstrap confidence intervals: percentile 95% intervals over seeds, from one generator seed.

Two implementations, one per kind of resampling, and no resampling loop of our own:

- :func:`interval`: rliable's (stratified) bootstrap of an aggregate over a (seeds x tasks [x points]) matrix;
- :func:`bootstrap_interval`: :func:`scipy.stats.bootstrap` of a statistic of one or more independent samples (a
  mean over seeds, a difference of two means), and :func:`mean_interval` / :func:`paired_interval` /
  :func:`difference_interval` built on it.

Both read the interval off the bootstrap distribution with :func:`numpy.percentile` at :data:`PERCENTILES`, as
rliable's backend (``arch``) does, so every interval of a report is the same percentile of its resamples.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

DEFAULT_REPS = 2000
"""Bootstrap replications (rliable's default is 50000; 2000 keeps a 28-task report to seconds)."""

DEFAULT_SEED = 0
"""Bootstrap generator seed (each estimate uses a fresh generator with it)."""

PERCENTILES = (2.5, 97.5)
"""The percentiles of the bootstrap distribution that bound a 95% interval (written out: ``100 * (1 - 0.95) / 2``
is not exactly 2.5 in floating point)."""

MIN_SEEDS_FOR_CI = 2
"""Seeds a bootstrap over seeds needs for an interval: every resample of one seed is that seed, so its "CI" is the
value itself ([x, x]), not an estimate of the uncertainty."""


def too_few_seeds_note(cells: dict[str, int]) -> str | None:
    """A warning naming the cells whose brackets are not confidence intervals (fewer than
    :data:`MIN_SEEDS_FOR_CI` seeds), or None when every cell has enough.

    :param cells: a cell's name (``"FQL on task"``) -> its number of seeds
    """
    few = [f"{name} ({n} seed{'s' if n != 1 else ''})" for name, n in cells.items() if n < MIN_SEEDS_FOR_CI]
    if not few:
        return None
    where = "every cell" if len(few) == len(cells) else ", ".join(few)
    return (
        f"Too few seeds for a confidence interval: {where}. A bootstrap over one seed resamples that seed "
        f"only, so its brackets are the value itself, not an uncertainty estimate; run at least {MIN_SEEDS_FOR_CI} "
        "seeds (the paper runs 5)."
    )


# -------------------------------------------------------------------------------------------------- scipy
def bootstrap_interval(
    samples: Sequence[Sequence[float] | np.ndarray],
    statistic: Callable[..., Any],
    reps: int = DEFAULT_REPS,
    seed: int = DEFAULT_SEED,
) -> tuple[float, list[float]]:
    """``statistic`` of independent samples with a percentile 95% CI from resampling each sample with replacement
    (:func:`scipy.stats.bootstrap`, the samples drawn in order from ``RandomState(seed)``).

    A sample of one value resamples to itself; it enters every resample as it is (scipy needs two values to resample,
    and numpy's legacy generator draws nothing for it, so the other samples' draws stay those of a full resampling).

    :param samples: the samples, each a 1-D sequence of at least one value
    :param statistic: vectorised statistic ``statistic(*samples, axis=-1)``, e.g. a difference of means
    :param reps: bootstrap replications
    :param seed: generator seed
    :return: the statistic of the samples, and its CI ``[low, high]``
    :raises ValueError: for an empty sample
    """
    from scipy import stats

    arrays = [np.asarray(s, dtype=float) for s in samples]
    if any(a.ndim != 1 or len(a) == 0 for a in arrays):
        raise ValueError(f"every sample must be a non-empty 1-D sequence, got shapes {[a.shape for a in arrays]}")
    point = float(statistic(*arrays, axis=-1))
    varying = [i for i, a in enumerate(arrays) if len(a) > 1]
    if not varying:
        return point, [point, point]

    def resampled(*drawn: np.ndarray, axis: int = -1) -> Any:
        full = list(arrays)
        for i, values in zip(varying, drawn):
            full[i] = values
        return statistic(*full, axis=axis)

    # ``random_state`` (not ``rng``): scipy hands a RandomState to its legacy ``randint``, the report's draws since
    # its first version; ``rng`` would take a Generator, whose bounded integers differ.
    result = stats.bootstrap(
        [arrays[i] for i in varying],
        resampled,
        n_resamples=reps,
        vectorized=True,
        method="percentile",
        random_state=np.random.RandomState(seed),
    )
    low, high = np.percentile(result.bootstrap_distribution, PERCENTILES)
    return point, [float(low), float(high)]


def _mean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return x.mean(axis=axis)


def _difference_of_means(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    return a.mean(axis=axis) - b.mean(axis=axis)


def mean_interval(x: Sequence[float] | np.ndarray, reps: int = DEFAULT_REPS, seed: int = DEFAULT_SEED) -> dict:
    """Mean of ``x`` with a percentile 95% CI from resampling its entries (:func:`bootstrap_interval`).

    :param x: (n,) scores, one per seed
    :param reps: bootstrap replications
    :param seed: generator seed
    :return: ``{"mean": ..., "ci": [low, high]}``
    """
    mean, ci = bootstrap_interval([x], _mean, reps, seed)
    return {"mean": mean, "ci": ci}


def paired_interval(a: np.ndarray, b: np.ndarray, reps: int, seed: int) -> tuple[float, list[float]]:
    """Mean of the per-seed differences ``a - b`` with a percentile 95% CI from resampling the seeds.

    :param a: (n,) scores, one per seed
    :param b: (n,) scores of the same seeds
    :param reps: bootstrap replications
    :param seed: generator seed
    """
    return bootstrap_interval([np.asarray(a, dtype=float) - np.asarray(b, dtype=float)], _mean, reps, seed)


def difference_interval(a: np.ndarray, b: np.ndarray, reps: int, seed: int) -> tuple[float, list[float]]:
    """Difference of means ``mean(a) - mean(b)`` of two independent groups of seeds, with a percentile 95% CI from
    resampling each group's seeds with replacement (the runs of two methods share no offline phase, so they are not
    paired).

    :param a: (n_a,) scores of one method
    :param b: (n_b,) scores of the other
    :param reps: bootstrap replications
    :param seed: generator seed
    """
    return bootstrap_interval([a, b], _difference_of_means, reps, seed)


# -------------------------------------------------------------------------------------------------- rliable
def random_state(seed: int) -> np.random.RandomState:
    """The generator rliable is handed (see :func:`seeded` for the one it really draws from).

    :param seed: generator seed
    """
    return np.random.RandomState(seed)


@contextlib.contextmanager
def seeded(seed: int) -> Iterator[None]:
    """Seed numpy's global generator for one rliable call, then restore it.

    rliable's stratified bootstrap draws its resampling indices from ``np.random`` whatever ``random_state`` it is
    given (``StratifiedBootstrap.update_indices``), so the global generator is what makes a CI reproducible.

    :param seed: generator seed
    """
    from sb3_cfp.common.checkpoints import isolated_rng

    with isolated_rng(seed), warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # arch's notice about the random_state rliable passes it
        yield


def interval(
    scores: np.ndarray, func: Callable[[np.ndarray], np.ndarray], reps: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """rliable's point estimate and percentile 95% CI of ``func`` over a (runs x tasks [x points]) matrix.

    :param scores: the scores
    :param func: aggregate returning a 1-D array
    :param reps: bootstrap replications
    :param seed: generator seed
    :return: point (k,), CI (2, k)
    """
    from rliable import library as rly

    with seeded(seed):
        point, ci = rly.get_interval_estimates(
            {"m": scores}, func, reps=reps, random_state=random_state(seed), method="percentile"
        )
    return np.asarray(point["m"], dtype=float), np.asarray(ci["m"], dtype=float)


def iqm_and_mean(x: np.ndarray) -> np.ndarray:
    """rliable's IQM and mean of a (runs x tasks) matrix, as the aggregate of :func:`interval`.

    :param x: the scores
    """
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])


def per_point(aggregate: Callable[[np.ndarray], float]) -> Callable[[np.ndarray], np.ndarray]:
    """An aggregate applied to each point of a (runs x tasks x points) matrix, as the aggregate of :func:`interval`.

    :param aggregate: a (runs x tasks) -> number aggregate
    """
    return lambda x: np.array([aggregate(x[..., i]) for i in range(x.shape[-1])])
