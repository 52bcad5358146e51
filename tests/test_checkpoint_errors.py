"""Every way a saved file can be damaged or foreign gets a CheckpointError naming the file and the problem, for every
algorithm class, through ``<Class>.load`` and ``sb3_cfp.load``; the file is left as it was."""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from helpers import PointEnv, make_dataset, make_model

import sb3_cfp
from sb3_cfp import ALGORITHMS, CheckpointError
from sb3_cfp.common.checkpoints import HEADER_KEY

KEYS = sorted(ALGORITHMS)


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One freshly built, saved model per class (nothing trained: only the file matters here)."""
    out = tmp_path_factory.mktemp("saved")
    paths = {}
    for key in KEYS:
        paths[key] = out / f"{key}.zip"
        make_model(key).save(paths[key])
    wide = out / "fql_wide.zip"
    make_model("fql", policy_kwargs=dict(net_arch=[16, 16, 16])).save(wide)
    paths["fql_wide"] = wide
    return paths


def members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def rewrite(path: Path, target: Path, change: dict[str, bytes | None]) -> Path:
    """A copy of the zip ``path`` with members replaced (bytes) or dropped (None)."""
    content = {**members(path), **change}
    with zipfile.ZipFile(target, "w") as archive:
        for name, value in content.items():
            if value is not None:
                archive.writestr(name, value)
    return target


def with_data(path: Path, target: Path, edit: Callable[[dict], None]) -> Path:
    data = json.loads(members(path)["data"])
    edit(data)
    return rewrite(path, target, {"data": json.dumps(data).encode()})


class Foreign:
    """Not a tensor: torch's weights-only loader refuses it."""


def foreign_torch_file() -> bytes:
    buffer = io.BytesIO()
    th.save({"x": Foreign()}, buffer)
    return buffer.getvalue()


def set_header(**fields) -> Callable[[dict], None]:
    def edit(data: dict) -> None:
        data[HEADER_KEY] = {**data[HEADER_KEY], **fields}

    return edit


def flip_a_byte(path: Path, target: Path, member: str) -> Path:
    """Corrupt one byte inside a stored member (its CRC no longer matches)."""
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo(member)
    offset = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra) + info.compress_size // 2
    raw[offset] ^= 0xFF
    target.write_bytes(bytes(raw))
    return target


# name -> (damage the saved file into target, the message a load must give)
DAMAGE: dict[str, tuple[Callable[[Path, Path], Path], str]] = {
    "empty file": (lambda p, t: (t.write_bytes(b""), t)[1], "not a readable zip archive"),
    "truncated zip": (lambda p, t: (t.write_bytes(p.read_bytes()[:200]), t)[1], "not a readable zip archive"),
    "no data member": (lambda p, t: rewrite(p, t, {"data": None}), "has no 'data' member"),
    "no policy.pth": (lambda p, t: rewrite(p, t, {"policy.pth": None}), "has no 'policy.pth' member"),
    "no optimiser member": (
        lambda p, t: rewrite(p, t, {"policy.critic_optimizer.pth": None}),
        "has no 'policy.critic_optimizer.pth' member",
    ),
    "policy.pth not a torch file": (
        lambda p, t: rewrite(p, t, {"policy.pth": b"not a torch file"}),
        "'policy.pth' member is not a torch.save file",
    ),
    "policy.pth with foreign objects": (
        lambda p, t: rewrite(p, t, {"policy.pth": foreign_torch_file()}),
        "holds objects other than tensors",
    ),
    "a flipped byte in policy.pth": (lambda p, t: flip_a_byte(p, t, "policy.pth"), "'policy.pth' member is damaged"),
    "data not JSON": (lambda p, t: rewrite(p, t, {"data": b"{not json"}), "'data' member is not JSON text"),
    "data not UTF-8": (lambda p, t: rewrite(p, t, {"data": b"\xff\xfe\x00"}), "'data' member is not JSON text"),
    "data a JSON list": (lambda p, t: rewrite(p, t, {"data": b"[1, 2]"}), "holds a JSON list, not the JSON object"),
    "data without spaces": (
        lambda p, t: with_data(p, t, lambda d: d.pop("observation_space")),
        r"lacks \['observation_space'\]",
    ),
    "header not a mapping": (lambda p, t: with_data(p, t, lambda d: d.update({HEADER_KEY: [1]})), "not a mapping"),
    "header without class": (
        lambda p, t: with_data(p, t, lambda d: d[HEADER_KEY].pop("class")),
        r"invalid fields: class \(missing; expected str\)",
    ),
    "header format a string": (
        lambda p, t: with_data(p, t, set_header(format="2")),
        r"invalid fields: format \('2'; expected int\)",
    ),
    "newer sb3-cfp": (
        lambda p, t: with_data(p, t, set_header(version="9.0.0", format=3)),
        r"saved by sb3-cfp 9\.0\.0 in file format 3, newer than .* upgrade sb3-cfp",
    ),
    "older format": (
        lambda p, t: with_data(p, t, set_header(version="0.1.0", format=1)),
        "in file format 1; .* Load it with the version that saved it",
    ),
}


def _snapshot(path: Path) -> tuple[int, bytes] | None:
    return (path.stat().st_mtime_ns, path.read_bytes()) if path.is_file() else None


@pytest.mark.parametrize("key", KEYS)
@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_damaged_file_gets_a_checkpoint_error(saved: dict[str, Path], tmp_path: Path, key: str, damage: str) -> None:
    make, message = DAMAGE[damage]
    path = make(saved[key], tmp_path / "damaged.zip")
    before = _snapshot(path)
    for load in (ALGORITHMS[key].load, sb3_cfp.load):
        with pytest.raises(CheckpointError, match=message) as info:
            load(path, env=PointEnv())
        assert str(path) in str(info.value)  # the message names the file
    assert _snapshot(path) == before and sorted(p.name for p in tmp_path.iterdir()) == ["damaged.zip"]


@pytest.mark.parametrize("key", KEYS)
def test_a_directory_is_not_a_saved_model(tmp_path: Path, key: str) -> None:
    (tmp_path / "run.zip").mkdir()
    for load in (ALGORITHMS[key].load, sb3_cfp.load):
        with pytest.raises(CheckpointError, match=r"is a directory, not a saved model: pass the \.zip file"):
            load(tmp_path / "run.zip")
        with pytest.raises(CheckpointError, match="is a directory"):
            load(tmp_path)


class WiderPointEnv(PointEnv):
    def __init__(self) -> None:
        super().__init__()
        self.observation_space = spaces.Box(-np.inf, np.inf, (5,), np.float32)


@pytest.mark.parametrize("key", KEYS)
@pytest.mark.parametrize(
    ("env", "message"),
    [
        (WiderPointEnv, "does not fit the env .* Observation spaces do not match"),
        (lambda: PointEnv(action_high=2.0), "does not fit the env .* Action spaces do not match"),
    ],
)
def test_a_file_that_does_not_fit_the_env(saved: dict[str, Path], key: str, env: Callable[[], gym.Env], message: str):
    before = _snapshot(saved[key])
    with pytest.raises(CheckpointError, match=message):
        ALGORITHMS[key].load(saved[key], env=env())
    assert _snapshot(saved[key]) == before


@pytest.mark.parametrize("member", ["policy.pth", "policy.actor_optimizer.pth"])
def test_members_of_another_model_do_not_fit(saved: dict[str, Path], tmp_path: Path, member: str) -> None:
    """Weights (or optimiser states) of deeper networks in a file whose settings build shallower ones."""
    path = rewrite(saved["fql"], tmp_path / "mixed.zip", {member: members(saved["fql_wide"])[member]})
    message = "its weights do not fit" if member == "policy.pth" else "its optimiser states do not fit"
    with pytest.raises(CheckpointError, match=message):
        sb3_cfp.load(path, env=PointEnv())


def test_an_intact_copy_still_loads(saved: dict[str, Path], tmp_path: Path) -> None:
    """The checks refuse nothing that SB3 writes: a rewritten but unchanged archive loads."""
    path = rewrite(saved["qcfql_cfp"], tmp_path / "copy.zip", {})
    assert type(sb3_cfp.load(path, env=PointEnv())) is ALGORITHMS["qcfql_cfp"]
    with open(path, "rb") as handle:  # an open file too, left at its position
        handle.seek(0)
        assert type(ALGORITHMS["qcfql_cfp"].load(handle, env=PointEnv())) is ALGORITHMS["qcfql_cfp"]


@pytest.fixture(scope="module")
def run_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A checkpoint folder of the experiments runner, taken online (with its online buffer rows)."""
    from sb3_cfp.experiments.checkpoints import save_checkpoint

    model = make_model("fql", offline_steps=2)
    model.learn(3)
    return save_checkpoint(model, tmp_path_factory.mktemp("run") / "checkpoints", extra={"compute": {}})


def _online_buffer_without_pos(path: Path) -> None:
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k != "pos"}
    np.savez(path, **arrays)


RUN_DAMAGE: dict[str, tuple[str, Callable[[Path], object], str]] = {
    "meta not JSON": ("meta.json", lambda p: p.write_bytes(b"{"), "cannot be read as JSON"),
    "meta a list": ("meta.json", lambda p: p.write_text("[]"), "is not a checkpoint's meta record"),
    "buffer not npz": ("online_buffer.npz", lambda p: p.write_bytes(b"junk"), "is not a readable .npz file"),
    "buffer without pos": ("online_buffer.npz", _online_buffer_without_pos, r"lacks \['pos'\]"),
    "model truncated": ("model.zip", lambda p: p.write_bytes(p.read_bytes()[:100]), "not a readable zip archive"),
}


@pytest.mark.parametrize("damage", sorted(RUN_DAMAGE))
def test_a_damaged_run_checkpoint_gets_a_checkpoint_error(run_checkpoint: Path, tmp_path: Path, damage: str) -> None:
    import shutil

    from sb3_cfp.experiments.checkpoints import load_checkpoint, read_meta

    member, make, message = RUN_DAMAGE[damage]
    folder = tmp_path / run_checkpoint.name
    shutil.copytree(run_checkpoint, folder)
    make(folder / member)
    with pytest.raises(CheckpointError, match=message) as info:
        read_meta(folder)
        load_checkpoint(folder, "fql", PointEnv(), dataset=make_dataset(4))
    assert str(folder / member) in str(info.value)
