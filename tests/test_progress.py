"""The progress display: one bar kind (SB3's) in every phase, one banner per phase, logger tables above the bar."""

from __future__ import annotations

import io
import sys

import pytest
import stable_baselines3.common.callbacks as sb3_callbacks
from helpers import make_model
from stable_baselines3.common.utils import configure_logger

from sb3_cfp.common import progress


@pytest.mark.parametrize("key", ["fql", "fql_cfp"])
def test_one_banner_per_phase_at_verbose_1(key: str, capsys: pytest.CaptureFixture[str]) -> None:
    model = make_model(key, verbose=1, offline_steps=6, warmup_steps=4, learning_starts=2)
    model.learn(8)
    lines = [line for line in capsys.readouterr().out.splitlines() if " phase: " in line]
    phases = ["offline", "warmup", "online"] if model.paradigm == "cfp" else ["offline", "online"]
    counts = {"offline": 6, "warmup": 4, "online": 8}
    assert lines == [progress.describe_phase(model, phase, counts[phase]) for phase in phases]


def test_no_banner_at_verbose_0(capsys: pytest.CaptureFixture[str]) -> None:
    make_model("fql_cfp", verbose=0, learning_starts=2).learn(4)
    assert " phase: " not in capsys.readouterr().out


def test_phase_bars_are_sb3s_kind(monkeypatch: pytest.MonkeyPatch) -> None:
    """The offline / warm-up bar is the class SB3's ProgressBarCallback draws online (tqdm.rich)."""
    made: list[object] = []
    original = progress.phase_bar

    def recording(*args: object, **kwargs: object) -> object:
        bar = original(*args, **kwargs)
        made.append(bar)
        return bar

    monkeypatch.setattr(progress, "phase_bar", recording)
    make_model("fql_cfp", learning_starts=2).learn(4, progress_bar=True)
    assert len(made) == 2 and all(type(bar) is sb3_callbacks.tqdm for bar in made), made
    assert progress.phase_bar(make_model("fql"), "offline", 5, show=False) is None


def test_logger_tables_follow_the_current_stdout(monkeypatch: pytest.MonkeyPatch) -> None:
    """A live rich bar swaps sys.stdout for its proxy: the logger's tables must go there, not to the old stdout."""
    logger = configure_logger(verbose=1)
    progress.print_above_bars(logger)
    live = io.StringIO()
    monkeypatch.setattr(sys, "stdout", live)
    logger.record("offline/updates", 5)
    logger.dump(step=5)
    assert "updates" in live.getvalue()


def test_describe_phase_refuses_a_phase_the_model_lacks() -> None:
    with pytest.raises(ValueError, match="no 'warmup' phase"):
        progress.describe_phase(make_model("fql"), "warmup", 3)
