"""Atomic writes (:mod:`sb3_cfp.common.atomic`): the file and its folder reach the disk before the write returns, a
failed write leaves the previous file as it was, and the JSON bytes keep their layout."""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

import pytest

from sb3_cfp.common.atomic import write_atomic, write_json


def test_write_json_layout(tmp_path: Path) -> None:
    data = {"zeta": 1, "alpha": [0.5, None, "é"], "nested": {"b": True, "a": {}}}
    assert write_json(tmp_path / "two.json", data).read_bytes() == (json.dumps(data, indent=2) + "\n").encode()
    assert write_json(tmp_path / "one.json", data, indent=1).read_text() == json.dumps(data, indent=1) + "\n"
    assert list(json.loads((tmp_path / "two.json").read_text())) == ["zeta", "alpha", "nested"]  # keys not sorted


@pytest.mark.parametrize(
    ("data", "allow_nan", "error"),
    [({"x": object()}, True, TypeError), ({"x": math.nan}, False, ValueError), ({"x": math.inf}, False, ValueError)],
)
def test_write_json_keeps_the_previous_file_when_the_data_cannot_be_written(
    tmp_path: Path, data: dict, allow_nan: bool, error: type[Exception]
) -> None:
    path = write_json(tmp_path / "records.json", {"kept": 1})
    before = path.read_bytes()
    with pytest.raises(error):
        write_json(path, data, allow_nan=allow_nan)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["records.json"]  # no temporary file left


def test_write_atomic_keeps_the_previous_file_when_the_write_fails(tmp_path: Path) -> None:
    path = write_json(tmp_path / "records.json", {"kept": 1})
    before = path.read_bytes()

    def half_write(handle: object) -> None:
        handle.write(b'{"par')  # type: ignore[attr-defined]
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="records.json.*No space left on device.*the previous file is unchanged"):
        write_atomic(path, half_write)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["records.json"]


@pytest.mark.skipif(os.name != "posix", reason="folders can be flushed on POSIX only")
def test_the_file_then_the_rename_reach_the_disk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    events: list[str] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(descriptor: int) -> None:
        events.append("fsync folder" if stat.S_ISDIR(os.fstat(descriptor).st_mode) else "fsync file")
        real_fsync(descriptor)

    def replace(source: str | os.PathLike[str], target: str | os.PathLike[str]) -> None:
        events.append("rename")
        real_replace(source, target)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    write_json(tmp_path / "sub" / "records.json", {"a": 1})
    assert events == ["fsync file", "rename", "fsync folder"]
