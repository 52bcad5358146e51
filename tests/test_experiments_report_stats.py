"""The report package: its bootstrap intervals are scipy's bootstrap with the report's draws, its LaTeX is pandas',
and it is split into modules of a readable size (sb3_cfp.experiments.report)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from sb3_cfp.experiments.report.stats import (
    PERCENTILES,
    bootstrap_interval,
    difference_interval,
    mean_interval,
    paired_interval,
)
from sb3_cfp.experiments.report.tables import latex_table, markdown

PACKAGE = Path(__file__).resolve().parents[1] / "sb3_cfp" / "experiments"


def success_rates(n: int, seed: int) -> np.ndarray:
    """``n`` seeds' success rates over 50 episodes."""
    return np.random.default_rng(seed).integers(0, 51, n) / 50


def resampled_means(x: np.ndarray, reps: int, generator: np.random.RandomState) -> np.ndarray:
    """The bootstrap means the committed reports were computed from: ``reps`` index rows drawn at once."""
    return x[generator.randint(0, len(x), size=(reps, len(x)))].mean(axis=1)


@pytest.mark.parametrize("n", [2, 3, 5, 7])
def test_a_mean_interval_keeps_the_draws_of_the_committed_reports(n: int) -> None:
    x = success_rates(n, seed=n)
    boot = resampled_means(x, 500, np.random.RandomState(3))
    assert mean_interval(x, 500, 3) == {"mean": float(x.mean()), "ci": np.percentile(boot, [2.5, 97.5]).tolist()}
    pairs = success_rates(n, seed=n + 10)
    diff = x - pairs
    expected = np.percentile(resampled_means(diff, 500, np.random.RandomState(3)), [2.5, 97.5]).tolist()
    assert paired_interval(x, pairs, 500, 3) == (float(diff.mean()), expected)


@pytest.mark.parametrize(("n_a", "n_b"), [(3, 5), (1, 4), (4, 1), (1, 1)])
def test_a_difference_interval_draws_each_group_in_turn(n_a: int, n_b: int) -> None:
    a, b = success_rates(n_a, seed=1), success_rates(n_b, seed=2)
    generator = np.random.RandomState(0)
    boot = resampled_means(a, 400, generator) - resampled_means(b, 400, generator)  # a group of one draws nothing
    mean, ci = difference_interval(a, b, 400, 0)
    assert mean == float(a.mean() - b.mean()) and ci == np.percentile(boot, [2.5, 97.5]).tolist()


def test_the_interval_is_scipys_bootstrap(monkeypatch: pytest.MonkeyPatch) -> None:
    calls, bootstrap = [], stats.bootstrap

    def recording(*args, **kwargs):
        calls.append(result := bootstrap(*args, **kwargs))
        return result

    monkeypatch.setattr(stats, "bootstrap", recording)
    x = success_rates(5, seed=0)
    entry = mean_interval(x, 300, 1)
    assert len(calls) == 1 and calls[0].bootstrap_distribution.shape == (300,)
    assert entry["ci"] == np.percentile(calls[0].bootstrap_distribution, PERCENTILES).tolist()


def test_one_value_is_its_own_interval_and_no_value_is_an_error() -> None:
    assert mean_interval([0.3]) == {"mean": 0.3, "ci": [0.3, 0.3]}
    with pytest.raises(ValueError, match="non-empty 1-D"):
        bootstrap_interval([[]], np.mean)
    with pytest.raises(ValueError, match="non-empty 1-D"):
        mean_interval(np.zeros((2, 2)))


def test_tables_render_as_before() -> None:
    header, rows = ["Task", "QC_CFP 100%"], [["lift_mh", "1.0 $\\rightarrow$ 2.0"], ["a&b", "--"]]
    assert latex_table(header, rows, "lc") == (
        "\\begin{tabular}{lc}\n\\toprule\nTask & QC\\_CFP 100\\% \\\\\n\\midrule\n"
        "lift\\_mh & 1.0 $\\rightarrow$ 2.0 \\\\\na\\&b & -- \\\\\n\\bottomrule\n\\end{tabular}\n"
    )
    assert markdown(["a", "b c"], [["1", "22"]]) == "| a | b c |\n|---|---|\n| 1 | 22 |\n"


def test_the_report_is_a_package_of_small_modules_without_a_resampling_loop() -> None:
    modules = sorted((PACKAGE / "report").glob("*.py"))
    assert {m.stem for m in modules} >= {"records", "stats", "analysis", "tables", "plots", "compare"}
    assert not (PACKAGE / "report.py").exists()
    sizes = {m.name: len(m.read_text().splitlines()) for m in modules}
    assert max(sizes.values()) <= 400, sizes
    for source in [*modules, PACKAGE / "plateau.py"]:
        text = source.read_text()
        assert ".randint(" not in text and ".integers(" not in text and ".choice(" not in text, source.name
