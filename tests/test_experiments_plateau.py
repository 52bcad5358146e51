"""The offline plateau rule and its report (sb3_cfp.experiments.plateau)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from sb3_cfp.experiments.plateau import MIN_SEEDS, analyse_plateaus, plateau_markdown, plateau_of


def curves(values_per_seed: dict[int, list[float]], points: list[int], algo: str = "fql") -> pd.DataFrame:
    rows = [
        {"algo": algo, "paradigm": "o2o", "env_id": "task", "seed": seed, "offline_updates": p, "success_rate": v}
        for seed, values in values_per_seed.items()
        for p, v in zip(points, values)
    ]
    return pd.DataFrame(rows)


POINTS = [5000, 10000, 15000, 20000, 25000, 30000]


def test_a_curve_that_rises_then_stays_flat_plateaus_where_it_stops_rising() -> None:
    table = curves(
        {
            0: [0.0, 0.2, 0.5, 0.52, 0.5, 0.5],
            1: [0.1, 0.3, 0.6, 0.6, 0.62, 0.58],
            2: [0.0, 0.25, 0.55, 0.5, 0.56, 0.55],
        },
        POINTS,
    )
    result = plateau_of(table)
    assert result["seeds"] == 3 and result["plateau"] == 15000 and result["plateaued"] is True
    mean, low, high = result["rise_last_third"]
    assert low <= 0.0 <= high or high <= 0.0


def test_a_curve_still_rising_at_the_end_has_not_plateaued() -> None:
    table = curves({s: [0.0, 0.1, 0.2, 0.3, 0.4, 0.5 + 0.01 * s] for s in range(4)}, POINTS)
    result = plateau_of(table)
    assert result["plateau"] == 30000 and result["plateaued"] is False  # only the last point has no later rise
    assert result["rise_last_third"][1] > 0


def test_too_few_seeds_get_no_verdict_and_the_table_says_so() -> None:
    table = curves({0: [0.0, 0.5, 0.5, 0.5, 0.5, 0.5], 1: [0.0, 0.4, 0.5, 0.5, 0.5, 0.5]}, POINTS)
    analysis = analyse_plateaus(table)
    entry = analysis["task/fql"]
    assert entry["plateau"] is None and entry["plateaued"] is None and entry["seeds"] == 2 < MIN_SEEDS
    assert "too few seeds (2 < 3)" in plateau_markdown(analysis)


def test_seeds_without_the_whole_curve_are_left_out() -> None:
    full = {s: [0.0, 0.2, 0.4, 0.4, 0.4, 0.4] for s in range(3)}
    table = pd.concat([curves(full, POINTS), curves({7: [0.0, 0.1]}, POINTS[:2])])
    assert plateau_of(table)["seeds"] == 3


@pytest.mark.parametrize("algo", ["fql", "fql_cfp"])
def test_methods_are_analysed_apart(algo: str) -> None:
    table = pd.concat(
        [
            curves({s: [0.1] * 6 for s in range(3)}, POINTS, "fql"),
            curves({s: [0.3] * 6 for s in range(3)}, POINTS, "fql_cfp"),
        ]
    )
    analysis = analyse_plateaus(table)
    expected = 0.1 if algo == "fql" else 0.3
    assert analysis[f"task/{algo}"]["mean"] == pytest.approx([expected] * 6)
    assert analysis[f"task/{algo}"]["plateau"] == 5000


def test_the_plateau_intervals_are_the_reports() -> None:
    def report_interval(x: np.ndarray) -> list[float]:  # the report's: 2000 resampled means, numpy's percentile
        means = x[np.random.RandomState(0).randint(0, len(x), size=(2000, len(x)))].mean(axis=1)
        return [float(x.mean()), *np.percentile(means, [2.5, 97.5]).tolist()]

    # five seeds where scipy's own quantile of these resamples differs from numpy's percentile in the last digits
    middle, last = np.array([0.56, 0.08, 0.02, 0.88, 0.76]), np.array([0.6, 0.1, 0.1, 0.84, 0.8])
    result = plateau_of(curves({s: [0.0, m, v] for s, (m, v) in enumerate(zip(middle, last))}, POINTS[:3]))
    assert [result["mean"][1], result["low"][1], result["high"][1]] == report_interval(middle)
    assert result["rise_last_third"] == report_interval(last - middle)  # the last point against the one at 2/3


def _write_curve(root, key: str, algo: str, seed: int, sha: str | None, values: list[float]) -> None:
    import json

    folder = root / "pretrained" / key
    folder.mkdir(parents=True)
    points = [{"offline_updates": p, "success_rate": v, "episodes": 10} for p, v in zip(POINTS, values)]
    (folder / "offline_curve.json").write_text(json.dumps({"points": points}))
    status = {"pretrain_config": {"algo": algo, "env_id": "task", "seed": seed}}
    if sha is not None:
        status["data"] = [{"path": "data/task.npz", "bytes": 10, "sha256": sha}]
    (folder / "pretrain.json").write_text(json.dumps(status))


def test_curves_on_different_data_are_refused_unless_allowed_and_then_listed(tmp_path) -> None:
    import json

    from sb3_cfp.experiments.plateau import write_plateau_report
    from sb3_cfp.experiments.report.records import MixedDataError

    results = tmp_path / "res"
    _write_curve(results, "a", "fql", 0, "a" * 64, [0.0, 0.1, 0.2, 0.2, 0.2, 0.2])
    _write_curve(results, "b", "fql", 1, "b" * 64, [0.0, 0.2, 0.3, 0.3, 0.3, 0.3])
    _write_curve(results, "c", "fql_cfp", 0, "a" * 64, [0.0, 0.0, 0.1, 0.1, 0.1, 0.1])
    with pytest.raises(MixedDataError, match=r"task: data aaaaaaaaaaaa: fql seed 0, fql_cfp seed 0; data bbbb"):
        write_plateau_report(results, tmp_path / "refused")
    assert not (tmp_path / "refused").exists()
    write_plateau_report(results, tmp_path / "out", allow_mixed_data=True)
    text = (tmp_path / "out" / "plateau.md").read_text()
    assert "the curves of task were trained on 2 versions of the data" in text
    assert "bbbbbbbbbbbb: fql seed 1" in text
    record = json.loads((tmp_path / "out" / "plateau.json").read_text())
    assert record["data versions"] == {"task": {"a" * 12: ["fql seed 0", "fql_cfp seed 0"], "b" * 12: ["fql seed 1"]}}
    assert record["task/fql"]["seeds"] == 2  # both versions' curves are in the analysis


def test_curves_on_one_data_version_report_without_a_data_note(tmp_path) -> None:
    from sb3_cfp.experiments.plateau import write_plateau_report

    results = tmp_path / "res"
    _write_curve(results, "a", "fql", 0, "a" * 64, [0.0, 0.1, 0.2, 0.2, 0.2, 0.2])
    _write_curve(results, "b", "fql", 1, "a" * 64, [0.0, 0.2, 0.3, 0.3, 0.3, 0.3])
    write_plateau_report(results, tmp_path / "out")
    assert "versions of the data" not in (tmp_path / "out" / "plateau.md").read_text()


def test_a_curve_flat_at_zero_is_at_the_floor_not_plateaued() -> None:
    # no later point is significantly higher, but only because success never leaves zero: no power, no plateau
    result = plateau_of(curves({s: [0.0, 0.0, 0.0, 0.02 * (s == 0), 0.0, 0.0] for s in range(3)}, POINTS))
    assert result["plateau"] == 5000 and result["at_floor"] is True and result["plateaued"] is False
    assert "no: at the floor" in plateau_markdown({"task/fql": {"env_id": "task", "algo": "fql", **result}})
