"""One phase driver and one checkpoint layout: every way of running the offline phase and the warm-up (the methods,
``learn()``, RL Zoo's ``ZooPhases``, the experiments runner) goes through ``PhaseDriver.run`` and writes the same
checkpoints; a run checkpoint folder of the earlier runner resumes exactly; the warm-up is set in one place."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import torch as th
from helpers import PointEnv, make_dataset, make_model

import sb3_cfp
from sb3_cfp.common import checkpoint_folder
from sb3_cfp.common.base import FlowOffPolicyAlgorithm
from sb3_cfp.common.callbacks import Checkpoint, PhaseCallback, ResetCriticAndWarmup
from sb3_cfp.common.phases import Phase, PhaseDriver
from sb3_cfp.experiments.checkpoints import latest_checkpoint, load_checkpoint, read_meta
from sb3_cfp.experiments.jobs import run_phase
from sb3_cfp.zoo.callbacks import ZooPhases

OFFLINE, WARMUP, EVERY = 7, 5, 3
EXPECTED = [
    "0-offline-000000000003",
    "0-offline-000000000006",
    "0-offline-000000000007",  # the end of the phase
    "1-warmup-000000000003",
    "1-warmup-000000000005",
]


def _state(model: Any) -> dict[str, th.Tensor]:
    return dict(model.policy.state_dict())


def _assert_same(a: Any, b: Any) -> None:
    sa, sb = _state(a), _state(b)
    assert sa.keys() == sb.keys() and all(th.equal(sa[k], sb[k]) for k in sa)


def _spy(monkeypatch: pytest.MonkeyPatch) -> tuple[list[str], list[tuple[Phase, int | None]]]:
    """Record every checkpoint written (by folder name) and every call of the phase driver."""
    saved: list[str] = []
    runs: list[tuple[Phase, int | None]] = []
    save, run = checkpoint_folder.save_checkpoint, PhaseDriver.run

    def save_and_note(*args: Any, **kwargs: Any) -> Path:
        path = save(*args, **kwargs)
        saved.append(path.name)
        return path

    def run_and_note(
        self: PhaseDriver, until: Phase = Phase.ONLINE, steps: int | None = None, progress_bar: bool | None = None
    ) -> None:
        runs.append((until, steps))
        run(self, until, steps, progress_bar)

    monkeypatch.setattr(checkpoint_folder, "save_checkpoint", save_and_note)
    monkeypatch.setattr(PhaseDriver, "run", run_and_note)
    return saved, runs


def _run_route(route: str, folder: Path) -> Any:
    model = make_model("fql_cfp", offline_steps=OFFLINE, warmup_steps=WARMUP)
    if route == "methods":
        checkpoint = Checkpoint(folder, every=EVERY, online_every=0, keep_last=None)
        model.pretrain_bc(callback=checkpoint)
        model.reset_critic_and_warmup(callback=checkpoint)
    elif route == "learn":
        model.learn(1, callback=[ResetCriticAndWarmup(), Checkpoint(folder, every=EVERY, online_every=0)])
    elif route == "zoo":
        model.learn(1, callback=[ZooPhases(save_freq=EVERY, save_path=str(folder))])
    else:
        records: dict[str, Any] = {"compute": {}}
        run_phase(model, "offline", folder, EVERY, records)
        run_phase(model, "warmup", folder, EVERY, records)
        assert records["compute"]["offline"]["updates"] == OFFLINE and records["compute"]["warmup"]["updates"] == WARMUP
    return model


@pytest.fixture(scope="module")
def end_of_warmup(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The model saved at the end of the warm-up by the plain methods."""
    folder = tmp_path_factory.mktemp("reference")
    _run_route("methods", folder)
    return sb3_cfp.load(folder / EXPECTED[-1] / "model.zip")


@pytest.mark.parametrize("route", ["methods", "learn", "zoo", "runner"])
def test_every_way_in_runs_the_one_driver_and_writes_the_same_checkpoints(
    route: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, end_of_warmup: Any
) -> None:
    saved, runs = _spy(monkeypatch)
    model = _run_route(route, tmp_path)
    assert runs, f"the {route} route did not go through PhaseDriver.run"
    assert saved == EXPECTED
    assert model.offline_updates == OFFLINE and model.warmup_updates == WARMUP
    # the same parameters at the end of the warm-up, whichever way the phases ran
    newest = checkpoint_folder.latest_checkpoint(tmp_path / "checkpoints" if route == "zoo" else tmp_path)
    assert newest is not None and newest.name == EXPECTED[-1]
    end = sb3_cfp.load(newest / "model.zip")
    _assert_same(end, end_of_warmup)
    assert end.phase == "online" and (end.offline_updates, end.warmup_updates) == (OFFLINE, WARMUP)


def test_a_run_checkpoint_folder_of_the_earlier_runner_resumes_exactly(tmp_path: Path) -> None:
    """A grid's ``<run>/checkpoints/1-warmup-000000000002/`` as the earlier runner wrote it (its name, ``model.zip``,
    its ``meta.json`` keys) continues bit for bit, through the runner's own resume path."""
    reference = make_model("fql_cfp", offline_steps=OFFLINE, warmup_steps=WARMUP)
    reference.pretrain_bc()
    reference.reset_critic_and_warmup()
    earlier = make_model("fql_cfp", offline_steps=OFFLINE, warmup_steps=WARMUP)
    earlier.pretrain_bc()
    earlier.reset_critic_and_warmup(steps=2)
    checkpoints = tmp_path / "checkpoints"
    folder = checkpoints / "1-warmup-000000000002"
    folder.mkdir(parents=True)
    earlier.save(folder / "model.zip")
    records = {"compute": {"offline": {"wall_s": 0.5, "updates": OFFLINE}, "warmup": {"wall_s": 0.1, "updates": 2}}}
    meta = {"phase": "warmup", "offline_updates": OFFLINE, "warmup_updates": 2, "num_timesteps": 0, "saved_at": 0.0}
    (folder / "meta.json").write_text(json.dumps({**meta, "extra": records}, indent=2) + "\n")

    newest = latest_checkpoint(checkpoints)
    assert newest == folder
    resumed_records = read_meta(newest)["extra"]
    resumed = load_checkpoint(newest, "fql_cfp", PointEnv(), dataset=make_dataset(4))
    assert resumed.phase == "warmup" and resumed.warmup_updates == 2 and resumed.critic_reset_done
    run_phase(resumed, "warmup", checkpoints, EVERY, resumed_records)
    _assert_same(resumed, reference)
    assert resumed_records["compute"]["warmup"]["updates"] == WARMUP
    assert resumed_records["compute"]["warmup"]["wall_s"] >= 0.1
    assert sb3_cfp.load_checkpoint(checkpoints, dataset=make_dataset(4)).warmup_updates == WARMUP  # its own save
    with pytest.raises(sb3_cfp.CheckpointError, match=r"is a directory, a checkpoint folder: pass '.*model\.zip'"):
        sb3_cfp.load(latest_checkpoint(checkpoints))


def test_load_checkpoint_names_model_files_of_the_earlier_flat_layout(tmp_path: Path) -> None:
    make_model("fql").save(tmp_path / "checkpoint_offline_0000000004.zip")
    with pytest.raises(FileNotFoundError, match=r"checkpoint_offline_0000000004\.zip.*sb3_cfp\.load\(path\)"):
        sb3_cfp.load_checkpoint(tmp_path)
    assert sb3_cfp.load(tmp_path / "checkpoint_offline_0000000004.zip").phase == "offline"  # nothing lost


@pytest.mark.parametrize("route", ["constructor", "load", "from_pretrained", "method", "callback", "zoo"])
def test_the_warmup_is_set_in_one_place(route: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[int | None, bool | None]] = []
    real = FlowOffPolicyAlgorithm.set_warmup

    def noted(self: Any, steps: int | None = None, q_loss: bool | None = None) -> None:
        calls.append((steps, q_loss))
        real(self, steps, q_loss)

    monkeypatch.setattr(FlowOffPolicyAlgorithm, "set_warmup", noted)
    cls = sb3_cfp.ALGORITHMS["fql_cfp"]
    if route == "constructor":
        model = make_model("fql_cfp", warmup_steps=3, warmup_q_loss=False)
    elif route in ("load", "from_pretrained"):
        make_model("fql_cfp").save(tmp_path / "m.zip")
        load = cls.load if route == "load" else cls.from_pretrained
        model = load(tmp_path / "m.zip", env=PointEnv(), warmup_steps=3, warmup_q_loss=False)
        with pytest.raises(ValueError, match="warmup_steps must be"):
            load(tmp_path / "m.zip", env=PointEnv(), warmup_steps=-1)
    else:
        model = make_model("fql_cfp", offline_steps=2)
        calls.clear()
        if route == "method":
            model.reset_critic_and_warmup(warmup_steps=3, q_loss=False)
        elif route == "callback":
            model.learn(1, callback=ResetCriticAndWarmup(warmup_steps=3, q_loss=False))
        else:
            model.learn(1, callback=ZooPhases(warmup_steps=3, q_loss=False))
    assert (3, False) in calls
    assert model.warmup_steps == 3 and model.warmup_q_loss is False


def test_an_o2o_model_refuses_a_warmup_wherever_it_is_set(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="FQL is conventional O2O and has no warm-up phase; got warmup_steps=5"):
        sb3_cfp.ALGORITHMS["fql"]("MlpPolicy", PointEnv(), warmup_steps=5)
    make_model("fql").save(tmp_path / "o2o.zip")
    with pytest.raises(ValueError, match="FQL is conventional O2O and has no warm-up phase; got warmup_steps=5"):
        sb3_cfp.ALGORITHMS["fql"].load(tmp_path / "o2o.zip", warmup_steps=5)


def test_the_driver_counts_what_each_phase_has_done_and_has_left() -> None:
    model = make_model("fql_cfp", offline_steps=OFFLINE, warmup_steps=WARMUP)
    driver = PhaseDriver(model)
    assert (driver.planned(Phase.OFFLINE), driver.planned(Phase.WARMUP), driver.planned(Phase.ONLINE)) == (7, 5, 0)
    model.run_phases("online", steps=4)  # a budget stops inside the offline phase
    assert model.phase == "offline" and model.phase_state.updates() == 4 and driver.remaining() == 3
    model.run_phases("warmup")  # the rest of the offline phase only: the warm-up has not started
    assert model.phase == "warmup" and model.phase_state.updates() == 0 and not model.critic_reset_done
    assert driver.remaining() == WARMUP and driver.progress_remaining() == 1.0
    model.run_phases("online", steps=2)
    assert model.critic_reset_done and model.phase_state.updates() == 2 and driver.remaining(Phase.WARMUP) == 3
    model.run_phases()
    assert model.phase == "online" and driver.progress_remaining() is None
    assert (model.phase_state.updates(Phase.OFFLINE), model.phase_state.updates(Phase.WARMUP)) == (7, 5)


class _StopAtPhaseEnd(PhaseCallback):
    def _on_phase_end(self, phase: str) -> bool:
        return False


def test_a_callback_that_stops_at_the_end_of_the_offline_phase_starts_no_warmup() -> None:
    model = make_model("fql_cfp", offline_steps=3, warmup_steps=2)
    model.learn(2, callback=_StopAtPhaseEnd())
    assert model.phase == "warmup" and model.offline_updates == 3 and not model.critic_reset_done
    assert model.num_timesteps == 0


@pytest.mark.parametrize("key", ["fql", "qcfql_cfp"])
def test_an_extended_offline_phase_is_the_longer_one(key: str, tmp_path: Path) -> None:
    """A model saved at the end of its offline phase, loaded and extended, trains bit for bit as one built with the
    larger budget (the equal-updates control that continues from a study's pretrained model)."""
    longer = make_model(key, offline_steps=OFFLINE + 4)
    longer.pretrain()
    shorter = make_model(key, offline_steps=OFFLINE)
    shorter.pretrain()
    assert shorter.phase != "offline"
    shorter.save(tmp_path / "model.zip")
    extended = sb3_cfp.load(tmp_path / "model.zip", dataset=make_dataset(4)).extend_offline(OFFLINE + 4)
    assert extended.phase == "offline" and extended.offline_steps == OFFLINE + 4
    extended.pretrain()
    _assert_same(extended, longer)
    assert extended.offline_updates == OFFLINE + 4 and extended.phase == longer.phase


def test_the_offline_phase_cannot_be_extended_once_what_follows_has_started() -> None:
    model = make_model("fql_cfp", offline_steps=3, warmup_steps=2)
    model.pretrain_bc()
    with pytest.raises(ValueError, match="below the current budget of 3"):
        model.extend_offline(2)
    assert model.extend_offline(3).phase == "warmup"  # the same budget: nothing to continue
    model.reset_critic_and_warmup(steps=1)
    with pytest.raises(RuntimeError, match="the warm-up has started"):
        model.extend_offline(5)
    o2o = make_model("fql", offline_steps=3)
    o2o.learn(2)
    with pytest.raises(RuntimeError, match=r"the online phase has started \(2 env steps\)"):
        o2o.extend_offline(5)
    with pytest.raises(ValueError, match="constant learning rate"):
        make_model("fql", offline_steps=3, learning_rate=lambda progress: 1e-3 * progress).extend_offline(5)
