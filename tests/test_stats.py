"""The success-rate interval shared by the quickstart, the diagnostics and the reports; the paired episodes test."""

from __future__ import annotations

import pytest

from sb3_cfp.common.stats import paired_episodes_test, wilson_interval


def test_wilson_interval() -> None:
    low, high = wilson_interval(0, 20)
    assert low == 0.0 and 0.15 < high < 0.17
    low, high = wilson_interval(10, 20)
    assert low < 0.5 < high and abs((low + high) / 2 - 0.5) < 1e-9
    assert wilson_interval(34, 50) == pytest.approx((0.542, 0.792), abs=2e-3)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    wide = wilson_interval(34, 50, confidence=0.99)
    assert wide[0] < 0.542 and wide[1] > 0.792


def test_wilson_interval_rejects_impossible_counts() -> None:
    with pytest.raises(ValueError, match="successes must lie in"):
        wilson_interval(21, 20)


def test_paired_episodes_test_counts_only_the_discordant_episodes() -> None:
    first = [1, 1, 1, 1, 1, 1, 1, 0, 0, 1]
    second = [0, 0, 0, 0, 0, 0, 0, 0, 0, 1]
    result = paired_episodes_test(first, second)
    assert result["first_only"] == 7 and result["second_only"] == 0
    assert result["p_value"] == pytest.approx(2 * 0.5**7)  # two-sided exact binomial of 7 of 7
    swapped = paired_episodes_test(second, first)
    assert (swapped["first_only"], swapped["second_only"]) == (0, 7) and swapped["p_value"] == result["p_value"]
    # the same totals, but the episodes disagree both ways: no evidence of a difference
    assert paired_episodes_test([1, 0, 1, 0], [0, 1, 1, 0])["p_value"] == 1.0
    assert paired_episodes_test([1, 0], [1, 0]) == {"first_only": 0, "second_only": 0, "p_value": 1.0}


def test_paired_episodes_test_rejects_unpaired_evaluations() -> None:
    with pytest.raises(ValueError, match="the same episodes: 3 against 2"):
        paired_episodes_test([1, 0, 1], [1, 0])
    with pytest.raises(ValueError, match="0 or 1"):
        paired_episodes_test([0.5], [1])
