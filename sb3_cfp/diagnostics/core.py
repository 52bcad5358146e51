"""The diagnostic's core: pure numpy functions from episodes, returns and Q values to metrics with bootstrap CIs.

Nothing here knows about SB3, torch or the toy MDP: :mod:`sb3_cfp.diagnostics.rollout` (an SB3 model in an env),
:mod:`sb3_cfp.diagnostics.callback` (the online part of a replay buffer) and :mod:`sb3_cfp.diagnostics.toy` (the
tabular toy MDP) all reduce their data to the same arrays and call these functions.

**Pairs.** A *pair* is a state and the action (or the action chunk of h primitive actions) executed from it. Chunks
run open loop from the episode start, so chunk starts are ``t = 0, h, 2h, ...``. Its Monte-Carlo return is
``G_t = sum_k gamma^k r_{t+k}`` over the rest of the episode (h-step discounting of a chunk is the same per-step
discounting). Which pairs are used (:func:`pair_starts`):

- a chunk cut by the episode end (``t + h > T``) is dropped: its h actions were not all executed, and the critic
  loss gives such samples weight 0 too;
- *time-limit truncation*: the return of a truncated episode misses the tail ``gamma^(T - t) V(s_T)``, so near the
  end it is biased (low for positive values, high for negative ones). A pair is kept only if at least
  ``min_remaining`` steps separate it from the point where the episode would be (or was) truncated, with
  ``gamma^min_remaining <= tail_tol`` (:func:`min_remaining_steps`). The rule looks at ``t`` only, never at whether
  the episode later terminated, so it selects no outcomes; the remaining tail bias is at most
  ``tail_tol * max |V|``. Episodes that terminate (OGBench singletask: success) have complete returns; the
  critic's bootstrap mask is 0 there, so ``Q(s_t, a_t)`` and ``G_t`` mean the same quantity.

**Metrics** of a critic's values ``Q`` against the returns ``G`` on the same pairs (:func:`point_metrics`):

- ``bias = mean(Q - G)``: unbiased for ``E[Q - Q^pi]`` over the visited pairs (up to the tail bias above);
- ``rmse = sqrt(mean((Q - G)^2))``: the RMSE *to returns*. ``E[(Q - G)^2] = E[(Q - Q^pi)^2] + E[Var(G | s, a)]``:
  it adds the return noise, so it bounds the RMSE to ``Q^pi`` from above and is comparable only between critics
  measured on the same pairs. The *difference* of two critics' MSEs on the same pairs is unbiased for the
  difference of their MSEs to ``Q^pi`` (the noise term cancels in expectation), which is what
  :func:`bootstrap_metrics` reports as ``mse_gap``;
- ``spearman``: rank correlation of ``Q`` with ``G`` (average ranks for ties, which sparse rewards produce); also
  attenuated by return noise; NaN if either side is constant.

**Confidence intervals**: :func:`scipy.stats.bootstrap` over *episodes* (pairs of one episode are correlated), one
statistic holding every metric of every critic so that all come from the same resamples and differences between
critics are paired; BCa intervals by default (percentile on request), since the per-episode contributions are skewed
(a few long episodes carry many pairs).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

METRICS = ("bias", "rmse", "spearman", "mse")
"""Metric names of :func:`point_metrics` and :func:`bootstrap_metrics`."""


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A point estimate with a bootstrap confidence interval (NaN bounds when there are too few episodes).

    :param value: point estimate on all pairs
    :param low: lower CI bound
    :param high: upper CI bound
    """

    value: float
    low: float
    high: float

    def to_dict(self) -> dict[str, float | None]:
        """JSON view (NaN becomes None)."""
        return {k: _finite_or_none(v) for k, v in dataclasses.asdict(self).items()}

    def contains(self, x: float) -> bool:
        """Whether ``x`` lies in the CI (False for a NaN CI)."""
        return bool(self.low <= x <= self.high)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


# ---------------------------------------------------------------------------- returns and pairs
def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """Reward-to-go of every step of one episode: ``G_t = sum_{k >= 0} gamma^k r_{t+k}`` up to the episode end.

    :param rewards: (T,) rewards of the episode
    :param gamma: discount in [0, 1]
    :return: (T,) float64 returns
    """
    rewards = np.asarray(rewards, dtype=np.float64).reshape(-1)
    out = np.empty_like(rewards)
    running = 0.0
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def min_remaining_steps(gamma: float, tail_tol: float) -> int:
    """Smallest L with ``gamma^L <= tail_tol``: pairs closer than L steps to a truncation are not used.

    :param gamma: discount in [0, 1]
    :param tail_tol: largest allowed weight of the missing tail, in (0, 1]; 1 keeps every pair
    :return: L (0 when ``tail_tol >= 1`` or ``gamma == 0``)
    """
    if not 0.0 < tail_tol <= 1.0:
        raise ValueError(f"tail_tol must lie in (0, 1], got {tail_tol}")
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
    if tail_tol >= 1.0 or gamma == 0.0:
        return 0
    if gamma == 1.0:
        raise ValueError("gamma = 1: a truncated return has no bounded tail; pass tail_tol=1 to keep every pair")
    return int(math.ceil(math.log(tail_tol) / math.log(gamma) - 1e-12))


def pair_starts(length: int, horizon: int, truncated_at: float, min_remaining: int) -> np.ndarray:
    """Chunk start steps of one episode whose chunk was fully executed and whose return is long enough.

    :param length: number of steps T of the episode
    :param horizon: chunk length h (1 for single actions)
    :param truncated_at: step at which the episode was or would have been truncated: T for a truncated episode,
        the env's time limit for a terminated one (``inf`` if there is none)
    :param min_remaining: keep ``t`` only if ``truncated_at - t >= min_remaining``
    :return: (n,) int64 start steps ``t = 0, h, 2h, ...`` with ``t + h <= T``
    """
    if horizon < 1:
        raise ValueError(f"horizon must be >= 1, got {horizon}")
    starts = np.arange(0, max(length - horizon + 1, 0), horizon, dtype=np.int64)
    return starts[truncated_at - starts >= min_remaining]


@dataclasses.dataclass(frozen=True)
class EpisodeInfo:
    """What the pair selection needs to know of one episode.

    :param length: number of steps T
    :param terminated: the episode ended in a terminal state (bootstrap mask 0)
    :param truncated: the episode was cut by a time limit (bootstrap mask 1)
    """

    length: int
    terminated: bool
    truncated: bool


def infer_time_limit(episodes: Sequence[EpisodeInfo], time_limit: int | None) -> float:
    """The step at which a terminated episode would have been truncated.

    :param episodes: the episodes
    :param time_limit: the env's time limit if known (``spec.max_episode_steps``)
    :return: ``time_limit``, else the longest truncated episode, else ``inf`` (no truncation seen)
    """
    if time_limit is not None:
        return float(time_limit)
    truncated = [e.length for e in episodes if e.truncated]
    return float(max(truncated)) if truncated else math.inf


def select_pairs(
    episodes: Sequence[EpisodeInfo], horizon: int, min_remaining: int, time_limit: int | None
) -> list[np.ndarray]:
    """:func:`pair_starts` of every episode.

    :param episodes: the episodes
    :param horizon: chunk length h
    :param min_remaining: see :func:`pair_starts`
    :param time_limit: see :func:`infer_time_limit`
    :return: one start array per episode
    """
    limit = infer_time_limit(episodes, time_limit)
    return [pair_starts(e.length, horizon, float(e.length) if e.truncated else limit, min_remaining) for e in episodes]


# ---------------------------------------------------------------------------- metrics
def _weighted_ranks(order: np.ndarray, group: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Average ranks under frequency weights (a pair of weight w counts as w copies).

    :param order: (N,) argsort of the values
    :param group: (N,) tie-group id of each sorted position (0, 0, 1, 2, 2, ...)
    :param weights: (B, N) frequency weights in the original order
    :return: (B, N) ranks in the original order (1-based; ties share the average rank)
    """
    w = weights[:, order]
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    group_weight = np.add.reduceat(w, starts, axis=1)
    before = np.cumsum(group_weight, axis=1) - group_weight
    sorted_ranks = (before + (group_weight + 1.0) / 2.0)[:, group]
    ranks = np.empty_like(sorted_ranks)
    ranks[:, order] = sorted_ranks
    return ranks


def _rank_structure(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    order = np.argsort(x, kind="stable")
    xs = x[order]
    group = np.concatenate([[0], np.cumsum(xs[1:] != xs[:-1])]).astype(np.int64)
    return order, group


def _weighted_pearson(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Row-wise weighted Pearson correlation; NaN where a side has zero variance. All arrays (B, N)."""
    total = w.sum(axis=1, keepdims=True)
    mx = (w * x).sum(axis=1, keepdims=True) / total
    my = (w * y).sum(axis=1, keepdims=True) / total
    dx, dy = x - mx, y - my
    cov = (w * dx * dy).sum(axis=1)
    var = (w * dx * dx).sum(axis=1) * (w * dy * dy).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = cov / np.sqrt(var)
    # Rank variance is zero only for constant inputs; tolerate rounding of a numerically tiny variance.
    return np.where(var > 1e-12 * np.maximum(total[:, 0], 1.0) ** 4, r, np.nan)


def weighted_spearman(q: np.ndarray, g: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Spearman rank correlation under frequency weights, one value per weight row.

    A bootstrap resample of episodes is the pairs with integer frequency weights. :func:`scipy.stats.spearmanr`
    takes no weights (scipy 1.17), so the replicates use weighted average ranks instead of materialising every
    resample; the result is ``spearmanr`` of the pairs repeated by their weights (tested), and with unit weights
    ``spearmanr`` itself.

    :param q: (N,) values
    :param g: (N,) returns
    :param weights: (B, N) non-negative integer weights (bootstrap counts)
    :return: (B,) correlations (NaN where one side is constant)
    """
    if q.shape[0] < 2:
        return np.full(weights.shape[0], np.nan)
    rq = _weighted_ranks(*_rank_structure(q), weights)
    rg = _weighted_ranks(*_rank_structure(g), weights)
    return _weighted_pearson(rq, rg, weights)


def point_metrics(q: np.ndarray, g: np.ndarray) -> dict[str, float]:
    """Bias, RMSE, MSE and Spearman of values ``q`` against returns ``g`` on the same pairs.

    :param q: (N,) critic values
    :param g: (N,) Monte-Carlo returns
    :return: ``{"bias", "rmse", "spearman", "mse"}``
    """
    q, g = np.asarray(q, np.float64), np.asarray(g, np.float64)
    if q.shape != g.shape or q.ndim != 1 or q.shape[0] == 0:
        raise ValueError(f"q and g must be equal-length non-empty vectors, got {q.shape} and {g.shape}")
    err = q - g
    mse = float(np.mean(err**2))
    return {"bias": float(np.mean(err)), "rmse": math.sqrt(mse), "spearman": spearman(q, g), "mse": mse}


def spearman(q: np.ndarray, g: np.ndarray) -> float:
    """:func:`scipy.stats.spearmanr` of ``q`` and ``g`` (average ranks for ties); NaN for fewer than 2 pairs or a
    constant side, without scipy's warning.

    :param q: (N,) values
    :param g: (N,) returns
    """
    if q.shape[0] < 2 or np.all(q == q[0]) or np.all(g == g[0]):
        return math.nan
    return float(stats.spearmanr(q, g).statistic)


@dataclasses.dataclass
class MetricTable:
    """Metrics of several critics on the same pairs, with paired bootstrap resamples.

    :param estimates: critic name -> metric name -> :class:`Estimate`
    :param gaps: ``"a - b"`` -> metric name -> :class:`Estimate` of the difference (paired resamples)
    :param n_pairs: number of pairs
    :param n_episodes: number of episodes that contributed at least one pair
    :param return_std: standard deviation of the returns over the pairs (the scale of the normalised metrics)
    """

    estimates: dict[str, dict[str, Estimate]]
    gaps: dict[str, dict[str, Estimate]]
    n_pairs: int
    n_episodes: int
    return_std: float

    def to_dict(self) -> dict[str, Any]:
        """JSON view."""
        return {
            "n_pairs": self.n_pairs,
            "n_episodes": self.n_episodes,
            "return_std": self.return_std,
            "critics": {c: {m: e.to_dict() for m, e in ms.items()} for c, ms in self.estimates.items()},
            "gaps": {c: {m: e.to_dict() for m, e in ms.items()} for c, ms in self.gaps.items()},
        }


def _replicates(
    counts: np.ndarray,
    values: Mapping[str, np.ndarray],
    returns: np.ndarray,
    ep_index: np.ndarray,
    spearman_for: Sequence[str],
    block: int,
) -> dict[str, dict[str, np.ndarray]]:
    """Every metric of every critic under each row of episode counts (bootstrap resamples or jackknife rows).

    :param counts: (R, M) how often each episode counts in each replicate
    :param values: critic name -> (N,) values
    :param returns: (N,) returns
    :param ep_index: (N,) episode index 0..M-1 of each pair
    :param spearman_for: critics whose Spearman is replicated (the others get none)
    :param block: replicates per rank computation
    :return: name -> metric -> (R,) replicate values
    """
    n_eps = counts.shape[1]
    n_per_ep = np.bincount(ep_index, minlength=n_eps).astype(np.float64)
    n_r = counts @ n_per_ep
    out: dict[str, dict[str, np.ndarray]] = {}
    for name, q in values.items():
        err = q - returns
        mse = counts @ np.bincount(ep_index, weights=err**2, minlength=n_eps) / n_r
        out[name] = {
            "bias": counts @ np.bincount(ep_index, weights=err, minlength=n_eps) / n_r,
            "mse": mse,
            "rmse": np.sqrt(mse),
        }
    ranked = [name for name in values if name in spearman_for]
    if ranked:
        rho = {name: np.empty(counts.shape[0]) for name in ranked}
        rg_struct = _rank_structure(returns)
        q_structs = {name: _rank_structure(values[name]) for name in ranked}
        for start in range(0, counts.shape[0], block):
            w = counts[start : start + block][:, ep_index].astype(np.float64)
            rg = _weighted_ranks(*rg_struct, w)
            for name in ranked:
                rho[name][start : start + block] = _weighted_pearson(_weighted_ranks(*q_structs[name], w), rg, w)
        for name in ranked:
            out[name]["spearman"] = rho[name]
    return out


INTERVALS: dict[str, str] = {"bca": "BCa", "percentile": "percentile"}
"""Interval names of :func:`bootstrap_metrics` -> the ``method`` of :func:`scipy.stats.bootstrap`."""


def episode_counts(resampled: np.ndarray, n_episodes: int) -> np.ndarray:
    """Resamples of episode ids as counts: row r says how often each episode is in resample r.

    :param resampled: (R, m) episode ids 0..M-1 (a bootstrap resample, m = M, or a jackknife one, m = M - 1)
    :param n_episodes: number of episodes M
    :return: (R, M) int counts
    """
    rows = resampled.shape[0]
    flat = (np.arange(rows)[:, None] * n_episodes + resampled).reshape(-1)
    return np.bincount(flat, minlength=rows * n_episodes).reshape(rows, n_episodes)


def bootstrap_metrics(
    values: Mapping[str, np.ndarray],
    returns: np.ndarray,
    episode: np.ndarray,
    gaps: Sequence[tuple[str, str]] = (),
    n_bootstrap: int = 1000,
    confidence: float = 0.95,
    rng: np.random.Generator | None = None,
    spearman_for: Sequence[str] | None = None,
    block: int = 64,
    interval: str = "bca",
) -> MetricTable:
    """Point estimates and episode-bootstrap CIs of :func:`point_metrics` for every critic, and paired gaps.

    :param values: critic name -> (N,) values on the pairs
    :param returns: (N,) Monte-Carlo returns
    :param episode: (N,) episode id of each pair (any integers)
    :param gaps: ``(a, b)`` names whose differences ``metric(a) - metric(b)`` are also reported
    :param n_bootstrap: bootstrap resamples (of episodes)
    :param confidence: CI level in (0, 1)
    :param rng: numpy generator (default: a fresh unseeded one)
    :param spearman_for: critics whose Spearman CI is bootstrapped (the costly part; default: all); the others get
        the point estimate and a NaN CI
    :param block: resamples processed at once by the rank computation (memory ~ block * N)
    :param interval: 'bca' (default) or 'percentile', the method of :func:`scipy.stats.bootstrap`
    :return: the table; CIs are NaN with fewer than 2 episodes
    """
    if interval not in INTERVALS:
        raise ValueError(f"interval must be one of {sorted(INTERVALS)}, got {interval!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    if n_bootstrap < 1:
        raise ValueError(f"n_bootstrap must be >= 1, got {n_bootstrap}")
    returns = np.asarray(returns, np.float64)
    _, ep_index = np.unique(np.asarray(episode), return_inverse=True)
    ep_index = ep_index.reshape(-1)
    n_eps = int(ep_index.max()) + 1 if ep_index.size else 0
    names = list(values)
    arrays = {name: np.asarray(values[name], np.float64) for name in names}
    for a, b in gaps:
        if a not in values or b not in values:
            raise KeyError(f"gap {a!r} - {b!r} names a critic that is not measured ({names})")
    points = {name: point_metrics(arrays[name], returns) for name in names}
    spearman_for = names if spearman_for is None else list(spearman_for)
    layout = [(name, m) for name in names for m in METRICS if m != "spearman" or name in spearman_for]
    layout += [((a, b), m) for a, b in gaps for m in METRICS if m != "spearman" or {a, b} <= set(spearman_for)]
    intervals: dict[tuple[Any, str], tuple[float, float]] = {}
    if n_eps >= 2:

        def replicates(resampled: np.ndarray, axis: int = -1) -> np.ndarray:
            """Every metric of ``layout`` on each resample of episode ids (the last axis): (len(layout), ...)."""
            ids = np.moveaxis(np.asarray(resampled, dtype=np.int64), axis, -1)
            counts = episode_counts(ids.reshape(-1, ids.shape[-1]), n_eps)
            reps = _replicates(counts, arrays, returns, ep_index, spearman_for, block)
            rows = [reps[k][m] if isinstance(k, str) else reps[k[0]][m] - reps[k[1]][m] for k, m in layout]
            return np.stack(rows).reshape(len(layout), *ids.shape[:-1])

        intervals = _episode_bootstrap(replicates, n_eps, layout, n_bootstrap, confidence, interval, rng)

    def estimate(point: float, key: Any, metric: str) -> Estimate:
        return Estimate(point, *intervals.get((key, metric), (math.nan, math.nan)))

    estimates = {name: {m: estimate(points[name][m], name, m) for m in METRICS} for name in names}
    gap_table = {f"{a} - {b}": {m: estimate(points[a][m] - points[b][m], (a, b), m) for m in METRICS} for a, b in gaps}
    return MetricTable(
        estimates=estimates,
        gaps=gap_table,
        n_pairs=int(returns.shape[0]),
        n_episodes=n_eps,
        return_std=float(np.std(returns)),
    )


def _episode_bootstrap(
    statistic: Any,
    n_episodes: int,
    layout: Sequence[tuple[Any, str]],
    n_bootstrap: int,
    confidence: float,
    interval: str,
    rng: np.random.Generator | None,
) -> dict[tuple[Any, str], tuple[float, float]]:
    """:func:`scipy.stats.bootstrap` over episode ids, every metric from the same resamples (paired).

    Two cases where scipy alone gives NaN: a metric that is undefined on some resamples (Spearman where a resample's
    values or returns are constant, as sparse rewards with few successes give) gets its interval from the resamples
    on which it is defined (the percentile interval where BCa's leave-one-episode-out jackknife is undefined too);
    a metric with the same value on every resample (the gap of two equal critics) gets that value as both bounds.

    :param statistic: episode ids (..., m) -> the metrics of ``layout`` (len(layout), ...)
    :param n_episodes: number of episodes M
    :param layout: the (critic or gap, metric) of each output row
    :param n_bootstrap: resamples
    :param confidence: CI level
    :param interval: a key of :data:`INTERVALS`
    :param rng: the generator of the resamples
    :return: (critic or gap, metric) -> (low, high); NaN where no resample defines the metric
    """
    options = dict(confidence_level=confidence, method=INTERVALS[interval], vectorized=True)
    data = (np.arange(n_episodes),)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)  # undefined rows are handled below
        result = stats.bootstrap(data, statistic, n_resamples=n_bootstrap, rng=rng, **options)
        low, high = (np.atleast_1d(bound).astype(float) for bound in result.confidence_interval)
        for row in np.flatnonzero(~(np.isfinite(low) & np.isfinite(high))):
            defined = result.bootstrap_distribution[row]
            defined = defined[np.isfinite(defined)]
            if defined.size == 0:
                continue
            if np.all(defined == defined[0]):  # every resample gives one value (e.g. a gap of equal critics)
                low[row] = high[row] = float(defined[0])
                continue
            only = dataclasses.replace(result, bootstrap_distribution=defined)
            for method in dict.fromkeys((options["method"], "percentile")):  # BCa, then percentile if still NaN
                one = stats.bootstrap(
                    data, lambda ids, axis=-1, r=row: statistic(ids, axis)[r], n_resamples=0, bootstrap_result=only,
                    **(options | {"method": method}),
                )  # fmt: skip
                low[row], high[row] = float(one.confidence_interval.low), float(one.confidence_interval.high)
                if np.isfinite(low[row]) and np.isfinite(high[row]):
                    break
    return {key: (float(lo), float(hi)) for key, lo, hi in zip(layout, low, high)}


def bias_by_time(q: np.ndarray, g: np.ndarray, time: np.ndarray, n_bins: int = 20) -> dict[str, list[float]]:
    """Mean ``Q - G`` over bins of the step within the episode (for the plot).

    :param q: (N,) values
    :param g: (N,) returns
    :param time: (N,) start step of each pair
    :param n_bins: number of equal-width bins over the observed steps
    :return: ``{"t": bin centres, "bias": mean error, "count": pairs per bin}`` (empty bins left out)
    """
    time = np.asarray(time, np.float64)
    if time.size == 0:
        return {"t": [], "bias": [], "count": []}
    edges = np.linspace(time.min(), time.max() + 1.0, n_bins + 1)
    which = np.clip(np.digitize(time, edges) - 1, 0, n_bins - 1)
    err = np.asarray(q, np.float64) - np.asarray(g, np.float64)
    count = np.bincount(which, minlength=n_bins)
    total = np.bincount(which, weights=err, minlength=n_bins)
    keep = count > 0
    centres = (edges[:-1] + edges[1:]) / 2.0
    return {
        "t": centres[keep].tolist(),
        "bias": (total[keep] / count[keep]).tolist(),
        "count": count[keep].astype(int).tolist(),
    }


# ---------------------------------------------------------------------------- recommendation
@dataclasses.dataclass(frozen=True)
class RecommendationRule:
    """Thresholds of :func:`recommend` (defaults and their evidence: ``docs/diagnostics.md``).

    :param min_episodes: fewer episodes with usable pairs give "inconclusive"
    :param mse_margin: with a reference critic: reset if the CI of ``(MSE(critic) - MSE(reference)) / Var(G)``
        lies above this, keep if it lies below it
    :param bias_tolerance: without a reference: the critic is *mismatched* if the CI of ``bias / std(G)`` lies
        outside ``[-bias_tolerance, bias_tolerance]``
    :param min_spearman: without a reference: also *mismatched* if the Spearman CI lies below this; *calibrated*
        needs the bias CI inside the tolerance band and the Spearman CI above this
    """

    min_episodes: int = 30
    mse_margin: float = 0.0
    bias_tolerance: float = 0.5
    min_spearman: float = 0.3

    def __post_init__(self) -> None:
        if self.min_episodes < 2:
            raise ValueError(f"min_episodes must be >= 2 (a CI needs 2 episodes), got {self.min_episodes}")
        if self.bias_tolerance < 0:
            raise ValueError(f"bias_tolerance must be >= 0, got {self.bias_tolerance}")
        if not -1.0 <= self.min_spearman <= 1.0:
            raise ValueError(f"min_spearman must lie in [-1, 1], got {self.min_spearman}")


@dataclasses.dataclass(frozen=True)
class Recommendation:
    """The rule's verdict.

    :param verdict: with a reference critic ``"reset_critic"``, ``"keep_critic"`` or ``"inconclusive"``; without
        one ``"critic_mismatched"``, ``"critic_calibrated"`` or ``"inconclusive"``
    :param basis: ``"reference"`` or ``"absolute"``
    :param reasons: the numbers behind the verdict, one sentence each
    """

    verdict: str
    basis: str
    reasons: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON view."""
        return {"verdict": self.verdict, "basis": self.basis, "reasons": list(self.reasons)}


def recommend(
    table: MetricTable, critic: str = "critic", reference: str | None = None, rule: RecommendationRule | None = None
) -> Recommendation:
    """Apply the recommendation rule to a metric table.

    With a reference critic (a fresh critic warmed up on the offline data for the same actor, i.e. what CFP would
    start online with), the rule compares the two on the same pairs through the paired MSE gap, whose expectation
    does not depend on the return noise. Without one it can only say whether the critic is far from the returns.

    :param table: output of :func:`bootstrap_metrics` (with the gap ``critic - reference`` if ``reference``)
    :param critic: name of the critic under test
    :param reference: name of the reference critic, or None
    :param rule: thresholds (default :class:`RecommendationRule`)
    :return: the verdict
    """
    rule = RecommendationRule() if rule is None else rule
    basis = "absolute" if reference is None else "reference"
    if table.n_episodes < rule.min_episodes:
        return Recommendation(
            "inconclusive",
            basis,
            (f"only {table.n_episodes} episodes with usable pairs (the rule needs {rule.min_episodes})",),
        )
    var = table.return_std**2
    if reference is not None:
        gap = table.gaps[f"{critic} - {reference}"]["mse"]
        if var <= 0:
            return Recommendation("inconclusive", basis, ("the returns are constant: the MSE gap is not normalised",))
        lo, hi, val = gap.low / var, gap.high / var, gap.value / var
        text = (
            f"(MSE({critic}) - MSE({reference})) / Var(G) = {val:.3f}, CI [{lo:.3f}, {hi:.3f}], "
            f"margin {rule.mse_margin:g}"
        )
        if lo > rule.mse_margin:
            return Recommendation("reset_critic", basis, (text, f"the {critic} is further from the returns"))
        if hi < rule.mse_margin:
            return Recommendation("keep_critic", basis, (text, f"the {critic} is closer to the returns"))
        return Recommendation("inconclusive", basis, (text, "the CI straddles the margin: collect more episodes"))
    est = table.estimates[critic]
    scale = table.return_std if table.return_std > 0 else 1.0
    b_lo, b_hi, b = est["bias"].low / scale, est["bias"].high / scale, est["bias"].value / scale
    rho = est["spearman"]
    reasons = [
        f"bias / std(G) = {b:.3f}, CI [{b_lo:.3f}, {b_hi:.3f}], tolerance {rule.bias_tolerance:g}",
        f"Spearman = {rho.value:.3f}, CI [{rho.low:.3f}, {rho.high:.3f}], minimum {rule.min_spearman:g}",
    ]
    tol = rule.bias_tolerance
    if b_hi < -tol or b_lo > tol or rho.high < rule.min_spearman:
        return Recommendation("critic_mismatched", basis, tuple(reasons))
    if -tol <= b_lo and b_hi <= tol and rho.low >= rule.min_spearman:
        return Recommendation("critic_calibrated", basis, tuple(reasons))
    return Recommendation("inconclusive", basis, (*reasons, "a CI straddles a threshold: collect more episodes"))


# ---------------------------------------------------------------------------- episodes -> pairs
@dataclasses.dataclass(frozen=True)
class Episode:
    """One recorded episode.

    :param observations: (T, obs_dim) observation before each step
    :param actions: (T, A) executed primitive actions, scaled to [-1, 1] as the critic sees them
    :param rewards: (T,) rewards
    :param terminated: ended in a terminal state
    :param truncated: cut by a time limit
    :param success: the success flag of the last step's ``info`` (``success``, else ``is_success``); None when the
        env reports none
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminated: bool
    truncated: bool
    success: bool | None = None

    @property
    def info(self) -> EpisodeInfo:
        """The :class:`EpisodeInfo` of the episode."""
        return EpisodeInfo(int(self.rewards.shape[0]), bool(self.terminated), bool(self.truncated))


@dataclasses.dataclass(frozen=True)
class PairBatch:
    """The pairs of a set of episodes, ready for a critic.

    :param observations: (N, obs_dim) state at each chunk start
    :param chunks: (N, h * A) the executed chunk, flattened as the critic takes it
    :param returns: (N,) Monte-Carlo return from the chunk start
    :param episode: (N,) index of the episode in the input list
    :param time: (N,) chunk start step within the episode
    :param n_candidates: pairs before the truncation filter (complete chunks only)
    """

    observations: np.ndarray
    chunks: np.ndarray
    returns: np.ndarray
    episode: np.ndarray
    time: np.ndarray
    n_candidates: int

    def __len__(self) -> int:
        return int(self.returns.shape[0])


def build_pairs(
    episodes: Sequence[Episode],
    horizon: int,
    gamma: float,
    min_remaining: int,
    time_limit: int | None = None,
) -> PairBatch:
    """Chunk-start pairs of every episode with their returns (selection: :func:`select_pairs`).

    :param episodes: the episodes
    :param horizon: chunk length h
    :param gamma: discount
    :param min_remaining: see :func:`pair_starts`
    :param time_limit: the env's time limit if known
    :return: the pairs (possibly empty)
    """
    if not episodes:
        raise ValueError("no episodes")
    starts = select_pairs([e.info for e in episodes], horizon, min_remaining, time_limit)
    no_filter = select_pairs([e.info for e in episodes], horizon, 0, None)
    obs_dim = episodes[0].observations.shape[1]
    act_dim = episodes[0].actions.shape[1]
    obs, chunks, rets, eps, times = [], [], [], [], []
    for i, (ep, t) in enumerate(zip(episodes, starts)):
        g = discounted_returns(ep.rewards, gamma)
        rows = t[:, None] + np.arange(horizon)
        obs.append(np.asarray(ep.observations, np.float32)[t].reshape(len(t), obs_dim))
        chunks.append(np.asarray(ep.actions, np.float32)[rows].reshape(len(t), horizon * act_dim))
        rets.append(g[t])
        eps.append(np.full(len(t), i, dtype=np.int64))
        times.append(t)
    return PairBatch(
        observations=np.concatenate(obs),
        chunks=np.concatenate(chunks),
        returns=np.concatenate(rets),
        episode=np.concatenate(eps),
        time=np.concatenate(times),
        n_candidates=int(sum(len(t) for t in no_filter)),
    )
