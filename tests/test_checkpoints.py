"""Checkpoints know their class and resume exactly: wrong-class loads fail, sb3_cfp.load picks the class, saves are
atomic, CFP-style fine-tuning from any saved actor, and a run killed in its offline and warm-up phases ends with the
same parameters as an uninterrupted one."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch as th
from helpers import PointEnv, make_dataset, make_model

import sb3_cfp
from sb3_cfp import ALGORITHMS
from sb3_cfp.common.callbacks import Checkpoint
from sb3_cfp.common.checkpoint_folder import latest_checkpoint, list_checkpoints
from sb3_cfp.common.checkpoints import CheckpointError

TESTS = Path(__file__).resolve().parent
KEYS = sorted(ALGORITHMS)


@pytest.fixture(scope="module")
def saved_models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One saved model per class, after a short run of every phase."""
    out = tmp_path_factory.mktemp("saved")
    paths = {}
    for key in KEYS:
        model = make_model(key, offline_steps=3, warmup_steps=2)
        model.learn(4)
        paths[key] = out / f"{key}.zip"
        model.save(paths[key])
    return paths


def _state(model) -> dict[str, th.Tensor]:
    tensors = dict(model.policy.state_dict())
    for name in ("actor_optimizer", "critic_optimizer"):
        for index, value in getattr(model.policy, name).state_dict()["state"].items():
            tensors.update({f"{name}.{index}.{k}": v for k, v in value.items() if isinstance(v, th.Tensor)})
    return tensors


def _assert_same(a, b) -> None:
    sa, sb = _state(a), _state(b)
    assert sa.keys() == sb.keys()
    different = [k for k in sa if not th.equal(sa[k], sb[k])]
    assert not different, different


@pytest.mark.parametrize(("saved", "loader"), [p for p in itertools.permutations(KEYS, 2)])
def test_every_wrong_class_load_raises(saved_models: dict[str, Path], saved: str, loader: str) -> None:
    saved_name, loader_name = ALGORITHMS[saved].__name__, ALGORITHMS[loader].__name__
    with pytest.raises(CheckpointError, match=rf"saved by {saved_name}, not {loader_name}: load it with {saved_name}"):
        ALGORITHMS[loader].load(saved_models[saved], env=PointEnv())


@pytest.mark.parametrize("key", KEYS)
def test_sb3_cfp_load_returns_the_saving_class(saved_models: dict[str, Path], key: str) -> None:
    direct = ALGORITHMS[key].load(saved_models[key], env=PointEnv())
    loaded = sb3_cfp.load(saved_models[key], env=PointEnv())
    assert type(loaded) is ALGORITHMS[key] and loaded.phase == "online"
    _assert_same(loaded, direct)


def test_foreign_and_old_files_are_refused(tmp_path: Path, saved_models: dict[str, Path]) -> None:
    from stable_baselines3 import SAC

    sac = SAC("MlpPolicy", PointEnv(), buffer_size=10, policy_kwargs=dict(net_arch=[8]))
    sac.save(tmp_path / "sac.zip")
    with pytest.raises(CheckpointError, match=r"a plain stable_baselines3 model \(SAC\)"):
        sb3_cfp.load(tmp_path / "sac.zip")
    with pytest.raises(CheckpointError, match="plain stable_baselines3 model"):
        ALGORITHMS["fql"].load(tmp_path / "sac.zip")
    # a file of the previous format (no header) and one of a future format
    model = ALGORITHMS["fql"].load(saved_models["fql"])
    model._checkpoint_header = None
    from stable_baselines3.common.base_class import BaseAlgorithm

    BaseAlgorithm.save(model, tmp_path / "old.zip")
    with pytest.raises(CheckpointError, match="before format 2"):
        ALGORITHMS["fql"].load(tmp_path / "old.zip")
    model._checkpoint_header = {"class": "FQL", "family": "fql", "version": "9.0.0", "format": 99}
    BaseAlgorithm.save(model, tmp_path / "future.zip")
    with pytest.raises(CheckpointError, match="sb3-cfp 9.0.0 in file format 99"):
        sb3_cfp.load(tmp_path / "future.zip")
    with pytest.raises(FileNotFoundError):
        sb3_cfp.load(tmp_path / "missing.zip")


@pytest.mark.parametrize("family", ["fql", "qc", "qcfql", "qcfql_nstep"])
def test_from_pretrained_o2o_checkpoint(tmp_path: Path, family: str) -> None:
    source = make_model(family, offline_steps=6)
    source.pretrain()
    source.save(tmp_path / "o2o.zip")
    cls = ALGORITHMS[f"{family}_cfp"]
    model = cls.from_pretrained(tmp_path / "o2o.zip", env=PointEnv(), dataset=make_dataset(4), warmup_steps=3)
    assert type(model) is cls and model.phase == "warmup" and model.critic_reset_done
    assert model.warmup_steps == 3 and model.warmup_updates == 0 and model.offline_updates == 6
    assert model.pretrained_from == type(source).__name__
    old, new = source.policy, model.policy
    for name in ("actor_bc_flow", "actor_onestep"):
        if getattr(old, name) is not None:
            for a, b in zip(getattr(old, name).parameters(), getattr(new, name).parameters()):
                assert th.equal(a, b)
    # the actor's Adam state comes from the file; the critic is a fresh initialisation with a fresh optimiser
    old_adam, new_adam = old.actor_optimizer.state_dict()["state"], new.actor_optimizer.state_dict()["state"]
    assert old_adam.keys() == new_adam.keys() and all(
        th.equal(old_adam[k]["exp_avg"], new_adam[k]["exp_avg"]) for k in old_adam
    )
    assert len(new.critic_optimizer.state) == 0
    critic = dict(new.critic.named_parameters())
    assert all(
        not th.equal(p, critic[n]) for n, p in old.critic.named_parameters() if n.endswith("weight") and "layers" in n
    )
    assert all(th.all(p == 0) for n, p in critic.items() if n.endswith("bias"))
    for a, b in zip(new.critic.parameters(), new.critic_target.parameters()):
        assert th.equal(a, b)
    model.learn(4)
    assert model.phase == "online" and model.warmup_updates == 3 and model.num_timesteps == 4
    model.save(tmp_path / "cfp.zip")
    assert type(sb3_cfp.load(tmp_path / "cfp.zip", env=PointEnv())) is cls


def test_from_pretrained_refuses_other_families_and_o2o_targets(saved_models: dict[str, Path]) -> None:
    with pytest.raises(CheckpointError, match="another algorithm family"):
        ALGORITHMS["fql_cfp"].from_pretrained(saved_models["qcfql"], env=PointEnv())
    with pytest.raises(CheckpointError, match="from_pretrained is for the"):
        ALGORITHMS["fql"].from_pretrained(saved_models["fql"], env=PointEnv())
    assert ALGORITHMS["fql_cfp"].from_pretrained(saved_models["fql_cfp"], env=PointEnv()).phase == "warmup"


@pytest.mark.parametrize("key", KEYS)
@pytest.mark.parametrize("stop", [("offline", 7), ("warmup", 3)])
def test_resume_in_process_is_bit_identical(tmp_path: Path, key: str, stop: tuple[str, int]) -> None:
    """Stop after some updates of a phase, save, load in a fresh model, finish: the same as never stopping."""
    phase, updates = stop
    if phase == "warmup" and not key.endswith("_cfp"):
        pytest.skip("O2O has no warm-up")
    reference = make_model(key, offline_steps=12, warmup_steps=6)
    reference.learn(5)
    run = make_model(key, offline_steps=12, warmup_steps=6)
    if phase == "offline":
        run.pretrain(steps=updates)
    else:
        run.pretrain()
        run.reset_critic_and_warmup(steps=updates)
    run.save(tmp_path / "mid.zip")
    th.manual_seed(123), np.random.seed(123)  # whatever happens in between, the file's random state is restored
    resumed = sb3_cfp.load(tmp_path / "mid.zip", env=PointEnv(), dataset=make_dataset(4))
    resumed.learn(5)
    _assert_same(resumed, reference)


def _run_script(algo: str, directory: Path, resume: bool, sleep: float) -> subprocess.Popen:
    cmd = [sys.executable, str(TESTS / "resume_script.py"), "--algo", algo, "--dir", str(directory)]
    cmd += ["--sleep", str(sleep)] + (["--resume"] if resume else [])
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.Popen(cmd, cwd=TESTS, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _kill_when(process: subprocess.Popen, directory: Path, phase: str, at_least: int, timeout: float = 120) -> str:
    """SIGKILL the process once a checkpoint of ``phase`` with ``count >= at_least`` is on disk."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        newest = latest_checkpoint(directory)
        if newest is not None and f"-{phase}-" in newest.name and int(newest.name.split("-")[-1]) >= at_least:
            process.send_signal(signal.SIGKILL)
            process.wait()
            return newest.name
        if process.poll() is not None:
            raise AssertionError(f"the run ended before a {phase} checkpoint: {process.stderr.read().decode()[-2000:]}")
        time.sleep(0.005)
    process.kill()
    raise AssertionError(f"no {phase} checkpoint after {timeout} s")


@pytest.mark.parametrize("algo", ["fql_cfp", "qcfql_cfp"])
def test_sigkill_in_offline_and_warmup_then_resume_matches_uninterrupted(tmp_path: Path, algo: str) -> None:
    straight = tmp_path / "straight"
    assert _run_script(algo, straight, resume=False, sleep=0.0).wait(timeout=300) == 0
    killed = tmp_path / "killed"
    first = _kill_when(_run_script(algo, killed, resume=False, sleep=0.02), killed, "offline", 15)
    second = _kill_when(_run_script(algo, killed, resume=True, sleep=0.02), killed, "warmup", 10)
    assert "offline" in first and "warmup" in second
    finish = _run_script(algo, killed, resume=True, sleep=0.0)
    assert finish.wait(timeout=300) == 0, finish.stderr.read().decode()[-2000:]
    a, b = sb3_cfp.load(straight / "final.zip"), sb3_cfp.load(killed / "final.zip")
    assert a.offline_updates == b.offline_updates == 60 and a.warmup_updates == b.warmup_updates == 40
    assert a.num_timesteps == b.num_timesteps == 12 and a._n_updates == b._n_updates
    _assert_same(a, b)


def test_kill_during_save_leaves_the_previous_checkpoint_loadable(tmp_path: Path) -> None:
    code = (
        "import sys; sys.path.insert(0, {!r})\n"
        "from helpers import make_model\n"
        "m = make_model('qcfql_cfp', policy_kwargs=dict(net_arch=[256, 256, 256]))\n"
        "m.save({!r}); print('ready', flush=True)\n"
        "while True:\n    m.save({!r})\n"
    ).format(str(TESTS), str(tmp_path / "ckpt.zip"), str(tmp_path / "ckpt.zip"))
    for delay in (0.07, 0.23):
        process = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, cwd=TESTS)
        assert process.stdout.readline().strip() == b"ready"
        time.sleep(delay)
        process.send_signal(signal.SIGKILL)
        process.wait()
        assert sb3_cfp.load(tmp_path / "ckpt.zip").phase == "offline"  # never a half-written file
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != "ckpt.zip"]
    assert all(name.startswith(".ckpt.zip.") and name.endswith(".tmp") for name in leftovers)


def test_checkpoint_callback_names_keeps_last_and_resumes_online(tmp_path: Path) -> None:
    model = make_model("qcfql_cfp", offline_steps=10, warmup_steps=4, learning_starts=3)
    callback = Checkpoint(tmp_path, every=4, online_every=5, keep_last=2, save_replay_buffer=True)
    model.learn(10, callback=callback)
    names = [p.name for p in list_checkpoints(tmp_path)]
    assert names == ["2-online-000000000005", "2-online-000000000010"]
    assert sorted(p.name for p in tmp_path.iterdir()) == names  # older ones pruned, buffers with them
    assert (tmp_path / names[-1] / "online_buffer.npz").is_file()
    assert model.last_checkpoint == str(tmp_path / names[-1])
    resumed = sb3_cfp.load_checkpoint(tmp_path, env=PointEnv(), dataset=make_dataset(4))
    assert resumed.num_timesteps == 10 and resumed._n_updates == model._n_updates
    assert resumed.replay_buffer.pos == model.replay_buffer.pos == 10  # no stored transition lost
    np.testing.assert_array_equal(resumed.replay_buffer.observations, model.replay_buffer.observations)
    before = resumed._n_updates
    resumed.learn(4, reset_num_timesteps=False)
    assert resumed.num_timesteps == 14 and resumed._n_updates == before + 4  # no update repeated or skipped
    assert resumed.replay_buffer.pos == 14 and resumed.replay_buffer.dones[9, 0] == 1  # the old episode was closed


def test_phase_checkpoints_every_n_updates(tmp_path: Path) -> None:
    model = make_model("fql_cfp", offline_steps=9, warmup_steps=5)
    callback = Checkpoint(tmp_path, every=4, online_every=0, keep_last=10)
    model.pretrain_bc(callback=callback)
    model.reset_critic_and_warmup(callback=callback)
    names = [p.name for p in list_checkpoints(tmp_path)]
    assert names == [
        "0-offline-000000000004",
        "0-offline-000000000008",
        "0-offline-000000000009",  # the end of the phase
        "1-warmup-000000000004",
        "1-warmup-000000000005",
    ]
    mid = sb3_cfp.load(tmp_path / names[1] / "model.zip", env=PointEnv(), dataset=make_dataset(4))
    assert mid.phase == "offline" and mid.offline_updates == 8
