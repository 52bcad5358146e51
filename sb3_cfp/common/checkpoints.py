"""What a saved model knows about itself, atomic writes, and the random-number state of exact resumption.

Every zip written by an sb3-cfp algorithm carries a small header in its ``data`` entry
(``{"class": "FQL_CFP", "version": "0.2.0", "format": 2}``). Loading checks it before anything else, so a file
saved by one class never turns into half of another (:func:`check_checkpoint_class`), and
:func:`checkpoint_class_name` lets :func:`sb3_cfp.load` pick the right class.

A checkpoint also holds the random state a resumed run needs to continue bit-identically on CPU: the torch and
numpy global generators (policy noise, flow noise) and the replay buffer's own index sampler
(:func:`capture_rng_state`, :func:`restore_rng_state`).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import pathlib
import random
import zipfile
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import torch as th

from sb3_cfp.version import __version__

FORMAT_VERSION = 2
"""Version of the saved-file layout; files of another format are refused with an explanation."""

HEADER_KEY = "_checkpoint_header"
"""Attribute (and key of the saved ``data`` entry) that holds the header."""


class CheckpointError(ValueError):
    """A saved file cannot be loaded by this class or this version of sb3-cfp."""


def checkpoint_header(class_name: str, family: str) -> dict[str, Any]:
    """The header written with a model: its class and algorithm family, the package version and the file format.

    :param class_name: the algorithm class, e.g. ``FQL_CFP``
    :param family: its family, e.g. ``fql`` (O2O and CFP classes of a family share their networks)
    """
    return {"class": class_name, "family": family, "version": __version__, "format": FORMAT_VERSION}


def _read_data(path: str | os.PathLike[str] | io.BufferedIOBase) -> dict[str, Any]:
    """The JSON ``data`` entry of a saved model (parameters are not read)."""
    if isinstance(path, io.BufferedIOBase):
        position = path.tell()
        try:
            with zipfile.ZipFile(path) as archive:
                raw = archive.read("data")
        finally:
            path.seek(position)
    else:
        location = pathlib.Path(path)
        if not location.exists() and location.with_suffix(".zip").exists():
            location = location.with_suffix(".zip")
        if not location.is_file():
            raise FileNotFoundError(f"no saved model at {os.fspath(path)!r}")
        try:
            with zipfile.ZipFile(location) as archive:
                raw = archive.read("data")
        except (zipfile.BadZipFile, KeyError) as exc:
            raise CheckpointError(f"{location} is not a saved SB3 / sb3-cfp model ({exc})") from exc
    return json.loads(raw)


def _saved_by(data: dict[str, Any]) -> str:
    """A description of who saved a file without an sb3-cfp header (e.g. ``a plain SB3 model (SAC)``)."""
    policy_class = data.get("policy_class")
    module = policy_class.get("__module__", "") if isinstance(policy_class, dict) else ""
    parts = module.split(".")
    if parts[0] in ("stable_baselines3", "sb3_contrib") and len(parts) > 1:
        return f"a plain {parts[0]} model ({parts[1].upper()})"
    if parts[0] == "sb3_cfp":
        return f"sb3-cfp before format {FORMAT_VERSION} (0.1.x), whose files this version cannot read"
    return f"an unknown library (policy module {module!r})"


def read_checkpoint_header(path: str | os.PathLike[str] | io.BufferedIOBase) -> dict[str, Any]:
    """The header of a file saved by this version's format.

    :param path: a saved model
    :raises CheckpointError: when the file was not written by sb3-cfp in this format (plain SB3, older sb3-cfp, ...)
    """
    data = _read_data(path)
    header = data.get(HEADER_KEY)
    if not isinstance(header, dict) or "class" not in header:
        raise CheckpointError(f"{os.fspath(path)!r} was saved by {_saved_by(data)}, not by sb3-cfp {__version__}")
    if header.get("format") != FORMAT_VERSION:
        raise CheckpointError(
            f"{os.fspath(path)!r} was saved by sb3-cfp {header.get('version')} in file format {header.get('format')}; "
            f"sb3-cfp {__version__} reads format {FORMAT_VERSION} only. Load it with the version that saved it"
        )
    return header


def checkpoint_class_name(path: str | os.PathLike[str] | io.BufferedIOBase) -> str:
    """The sb3-cfp class that saved ``path`` (see :func:`read_checkpoint_header`).

    :param path: a saved model
    """
    return str(read_checkpoint_header(path)["class"])


def checkpoint_family(path: str | os.PathLike[str] | io.BufferedIOBase) -> str:
    """The algorithm family of the class that saved ``path`` (see :func:`read_checkpoint_header`).

    :param path: a saved model
    """
    return str(read_checkpoint_header(path)["family"])


def check_checkpoint_class(path: str | os.PathLike[str] | io.BufferedIOBase, cls: type) -> None:
    """Refuse to load a file into a class other than the one that saved it.

    :param path: a saved model
    :param cls: the class ``load`` was called on
    :raises CheckpointError: naming both classes and what to call instead
    """
    header = read_checkpoint_header(path)
    saved = str(header["class"])
    if saved != cls.__name__:
        hint = ""
        if getattr(cls, "paradigm", None) == "cfp" and header.get("family") == cls.family():  # type: ignore[attr-defined]
            hint = f" To fine-tune its actor with a fresh critic, use {cls.__name__}.from_pretrained(...)."
        raise CheckpointError(
            f"{os.fspath(path)!r} was saved by {saved}, not {cls.__name__}: load it with {saved}.load(...) or "
            f"sb3_cfp.load(...).{hint}"
        )


def zip_path(path: str | os.PathLike[str]) -> pathlib.Path:
    """The file SB3 writes for ``path`` (``.zip`` appended when the name has no suffix).

    :param path: the path given to ``save``
    """
    location = pathlib.Path(path)
    return location if location.suffix else location.with_suffix(".zip")


def write_atomic(path: str | os.PathLike[str], write: Callable[[io.BufferedWriter], None]) -> pathlib.Path:
    """Write a file through a temporary file in the same directory, then rename it into place.

    A process killed in the middle leaves the previous file intact (and at worst a hidden ``.tmp`` file).

    :param path: the target
    :param write: writes the content into the open binary file it is given
    :return: the target path
    """
    target = pathlib.Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target


def capture_rng_state(buffer: Any = None) -> dict[str, Any]:
    """The random state of the process that a resumed run restores.

    :param buffer: the replay buffer, whose index samplers (``rng``, and ``device_rng`` when it samples offline
        chunks on the device) are recorded too
    """
    buffer_rng = getattr(buffer, "rng", None)
    device_rng = getattr(buffer, "device_rng", None)
    state: dict[str, Any] = {
        "torch": th.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
        "buffer": None if buffer_rng is None else buffer_rng.bit_generator.state,
        "buffer_device": None if device_rng is None else device_rng.get_state(),
    }
    if th.cuda.is_available() and th.cuda.is_initialized():
        state["torch_cuda"] = th.cuda.get_rng_state_all()
    return state


def restore_rng_state(state: dict[str, Any], buffer: Any = None) -> None:
    """Put back what :func:`capture_rng_state` recorded.

    :param state: the recorded state
    :param buffer: the replay buffer (its samplers are updated in place)
    """
    th.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    restore_buffer_rng_state(state, buffer)


@contextlib.contextmanager
def isolated_rng(seed: int | None = None) -> Iterator[None]:
    """Run a block (an evaluation) without touching the random streams of training.

    The torch, numpy (global) and Python ``random`` states are recorded, seeded with ``seed`` for the block when it
    is given, and put back afterwards, so a run draws the same numbers whether or not (and however often) it is
    evaluated.

    :param seed: seed of the block (None: the block continues from the current states, which are then restored)
    """
    saved = capture_rng_state(None)
    try:
        if seed is not None:
            th.manual_seed(seed)
            np.random.seed(seed % 2**32)
            random.seed(seed)
        yield
    finally:
        restore_rng_state(saved, None)


def restore_buffer_rng_state(state: dict[str, Any], buffer: Any) -> None:
    """Put back the replay buffer's samplers recorded by :func:`capture_rng_state` (e.g. after loading a buffer).

    :param state: the recorded state
    :param buffer: the replay buffer
    """
    if getattr(buffer, "rng", None) is not None and state.get("buffer") is not None:
        buffer.rng.bit_generator.state = state["buffer"]
    if getattr(buffer, "device_rng", None) is not None and state.get("buffer_device") is not None:
        buffer.device_rng.set_state(state["buffer_device"])
    if "torch_cuda" in state and th.cuda.is_available():
        th.cuda.set_rng_state_all(state["torch_cuda"])
