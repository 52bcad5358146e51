"""The verdict-vs-outcome agreement (sb3_cfp/experiments/agreement.py): per seed, against a direct count."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import TASKS, fake_results
from scipy import stats

from sb3_cfp.experiments.__main__ import main
from sb3_cfp.experiments.agreement import agreement, agreement_table, read_verdicts, study_successes


def _verdict_file(folder: Path, seed: int, verdict: str) -> Path:
    path = folder / f"seed{seed}" / "critic_mismatch.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({"settings": {"seed": seed}, "recommendation": {"verdict": verdict}}))
    return path


def test_agreement_counts_the_decided_seeds() -> None:
    verdicts = {0: "reset_critic", 1: "keep_critic", 2: "inconclusive", 3: "critic_mismatched", 4: "reset_critic"}
    o2o = {0: 0.3, 1: 0.5, 2: 0.1, 3: 0.4, 4: 0.2, 5: 0.9}
    cfp = {0: 0.4, 1: 0.6, 2: 0.9, 3: 0.4, 4: 0.5}
    result = agreement(verdicts, o2o, cfp)
    # seed 0: predicted above, above -> agrees; 1: predicted not, above -> no; 3: predicted above, a tie -> no;
    # 4: above -> agrees; 2 inconclusive is left out; 5 has no verdict
    assert [r["agrees"] for r in result["rows"]] == [True, False, None, False, True]
    assert (result["decided"], result["agree"], result["rate"]) == (4, 2, 0.5)
    ci = stats.binomtest(2, 4).proportion_ci(method="exact")
    assert result["ci"] == pytest.approx([ci.low, ci.high])
    assert result["inconclusive"] == [2] and result["unmatched"] == [5]
    table = agreement_table(result)
    assert "2 of 4 decided seeds, 50%" in table and "[5]" in table


def test_agreement_without_a_decided_seed_gives_no_rate() -> None:
    result = agreement({0: "inconclusive"}, {0: 0.1}, {0: 0.2})
    assert result["rate"] is None and result["ci"] is None
    assert "no agreement rate" in agreement_table(result)
    with pytest.raises(ValueError, match="no seed has a verdict"):
        agreement({0: "reset_critic"}, {1: 0.1}, {1: 0.2})


def test_read_verdicts_refuses_bad_records(tmp_path: Path) -> None:
    _verdict_file(tmp_path / "a", 0, "reset_critic")
    _verdict_file(tmp_path / "a", 1, "critic_calibrated")
    assert read_verdicts([tmp_path / "a"]) == {0: "reset_critic", 1: "critic_calibrated"}
    _verdict_file(tmp_path / "b", 0, "keep_critic")
    with pytest.raises(ValueError, match="two critic-mismatch records of seed 0"):
        read_verdicts([tmp_path / "a", tmp_path / "b"])
    bad = _verdict_file(tmp_path / "c", 2, "maybe")
    with pytest.raises(ValueError, match="unknown verdict 'maybe'"):
        read_verdicts([bad])
    bad.write_text("{")
    with pytest.raises(ValueError, match="not a critic-mismatch record"):
        read_verdicts([bad])
    with pytest.raises(ValueError, match="does not exist"):
        read_verdicts([tmp_path / "nothing"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="holds no critic_mismatch.json"):
        read_verdicts([tmp_path / "empty"])


def test_cli_reads_the_study_records(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    truth = fake_results(tmp_path / "study", [0, 1, 2], np.random.default_rng(0))
    for seed, verdict in enumerate(["reset_critic", "keep_critic", "critic_mismatched"]):
        _verdict_file(tmp_path / "diag", seed, verdict)
    final = {
        (r["algo"], r["seed"]): r["evaluations"][-1]["success_rate"] for r in truth.values() if r["env_id"] == TASKS[1]
    }
    assert study_successes(tmp_path / "study", "fql", TASKS[1]) == {s: final["fql", s] for s in range(3)}
    out = tmp_path / "out"
    argv = [
        "agreement",
        str(tmp_path / "diag"),
        "--study",
        str(tmp_path / "study"),
        "--env",
        TASKS[1],
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    record = json.loads((out / "agreement.json").read_text())
    above = [final["fql_cfp", s] > final["fql", s] for s in range(3)]
    assert [r["observed"] for r in record["rows"]] == above
    assert record["agree"] == sum(a == p for a, p in zip(above, [True, False, True]))
    assert (out / "agreement.md").read_text() in capsys.readouterr().out
    # three tasks in the study: the task must be named
    assert main(argv[:4]) == 2 and "name one (--env)" in capsys.readouterr().err
