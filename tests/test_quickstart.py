"""The README's main job, at a tiny budget: all phases, evaluations, JSON and the learning-curve PNG."""

from __future__ import annotations

import json

from sb3_cfp.quickstart import main, wilson_interval


def test_wilson_interval() -> None:
    low, high = wilson_interval(0, 20)
    assert low == 0.0 and 0.15 < high < 0.17
    low, high = wilson_interval(10, 20)
    assert low < 0.5 < high and abs((low + high) / 2 - 0.5) < 1e-9


def test_quickstart_tiny(ogbench_data_dir, tmp_path) -> None:
    out = tmp_path / "qs"
    main(
        [
            "--env", "cube-double-play-singletask-task2-v0", "--data-dir", str(ogbench_data_dir),
            "--offline-steps", "3", "--warmup-steps", "2", "--online-steps", "4", "--eval-every", "2",
            "--eval-episodes", "1", "--width", "16", "--depth", "1", "--batch-size", "8", "--threads", "1",
            "--out", str(out),
        ]
    )  # fmt: skip
    result = json.loads((out / "evaluations.json").read_text())
    assert [p["online_steps"] for p in result["evaluations"]] == [0, 2, 4]
    assert 0.0 <= result["after_offline_success_rate"] <= 1.0
    assert (out / "learning_curve.png").stat().st_size > 1000
    assert (out / "fql_cfp_model.zip").exists()
