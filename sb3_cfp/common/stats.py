"""Small statistics shared by the reports: the interval of a success rate, and a paired test of two evaluations."""

from __future__ import annotations

from collections.abc import Sequence


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a success rate (scipy's ``binomtest``); ``(0, 1)`` for zero trials.

    :param successes: successful episodes
    :param trials: episodes
    :param confidence: interval level
    """
    if trials == 0:
        return 0.0, 1.0
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must lie in [0, trials={trials}], got {successes}")
    from scipy.stats import binomtest

    ci = binomtest(int(successes), int(trials)).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def paired_episodes_test(first: Sequence[float], second: Sequence[float]) -> dict[str, float | int]:
    """Exact McNemar test of two evaluations that ran the same episodes (episode ``i`` from the same start state and
    noise seed in both): only the episodes on which they disagree count, and under "no difference" each of those is
    equally likely to favour either side (scipy's two-sided ``binomtest``).

    :param first: per-episode successes (0 or 1) of the first evaluation
    :param second: those of the second, episode by episode
    :return: ``first_only`` and ``second_only`` (the discordant episodes) and the two-sided ``p_value`` (1 when
        they agree on every episode)
    :raises ValueError: for evaluations of different lengths or successes other than 0 / 1
    """
    if len(first) != len(second):
        raise ValueError(f"the evaluations must run the same episodes: {len(first)} against {len(second)}")
    if any(float(v) not in (0.0, 1.0) for v in (*first, *second)):
        raise ValueError("per-episode successes must be 0 or 1")
    flags = [(bool(a), bool(b)) for a, b in zip(first, second)]
    first_only = sum(a and not b for a, b in flags)
    second_only = sum(b and not a for a, b in flags)
    if first_only + second_only == 0:
        return {"first_only": 0, "second_only": 0, "p_value": 1.0}
    from scipy.stats import binomtest

    p_value = binomtest(first_only, first_only + second_only, 0.5).pvalue
    return {"first_only": first_only, "second_only": second_only, "p_value": float(p_value)}
