"""The success-rate interval shared by the quickstart, the diagnostics and the reports."""

from __future__ import annotations

import pytest

from sb3_cfp.common.stats import wilson_interval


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
