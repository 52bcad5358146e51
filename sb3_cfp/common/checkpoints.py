"""What a saved model knows about itself and the random-number state of exact resumption (the atomic writes are
:mod:`sb3_cfp.common.atomic`).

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
import pickle
import random
import zipfile
import zlib
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch as th

from sb3_cfp.version import __version__

FORMAT_VERSION = 2
"""Version of the saved-file layout; files of another format are refused with an explanation."""

HEADER_KEY = "_checkpoint_header"
"""Attribute (and key of the saved ``data`` entry) that holds the header."""


class CheckpointError(ValueError):
    """A saved file that cannot be loaded: damaged, foreign, of another class or version, or not fitting the env.

    The message names the file, what is wrong with it and, where it can, what to do. A failed load changes nothing
    (the file is only read).
    """


SAVED_TORCH_ATTRIBUTES: tuple[str, ...] = ("policy", "policy.actor_optimizer", "policy.critic_optimizer")
"""The torch state dicts every sb3-cfp file holds, one ``<name>.pth`` member each (SB3's ``_get_torch_save_params``)."""

REQUIRED_DATA_KEYS: tuple[str, ...] = ("policy_class", "observation_space", "action_space")
"""Entries of the ``data`` member without which SB3 cannot rebuild the model or check the env."""

HEADER_FIELDS: dict[str, type] = {"class": str, "family": str, "version": str, "format": int}
"""The header's fields and their types."""


def checkpoint_header(class_name: str, family: str) -> dict[str, Any]:
    """The header written with a model: its class and algorithm family, the package version and the file format.

    :param class_name: the algorithm class, e.g. ``FQL_CFP``
    :param family: its family, e.g. ``fql`` (O2O and CFP classes of a family share their networks)
    """
    return {"class": class_name, "family": family, "version": __version__, "format": FORMAT_VERSION}


def _describe(path: str | os.PathLike[str] | io.BufferedIOBase) -> str:
    """How a message names the file (an open file by its ``name`` when it has one)."""
    if isinstance(path, io.BufferedIOBase):
        return repr(getattr(path, "name", "<open file>"))
    return repr(os.fspath(path))


def _locate(path: str | os.PathLike[str]) -> pathlib.Path:
    """The file SB3 would read for ``path`` (``.zip`` appended when only that exists)."""
    location = pathlib.Path(path)
    if not location.exists() and location.with_suffix(".zip").exists():
        location = location.with_suffix(".zip")
    if location.is_dir():
        inside = location / "model.zip"
        what = "not a saved model: pass the .zip file"
        if inside.is_file():
            what = f"a checkpoint folder: pass {str(inside)!r}"
        raise CheckpointError(
            f"{os.fspath(path)!r} is a directory, {what} (sb3_cfp.load_checkpoint(dir) loads the newest checkpoint "
            "folder under dir)"
        )
    if not location.is_file():
        raise FileNotFoundError(f"no saved model at {os.fspath(path)!r}")
    return location


@contextlib.contextmanager
def _open_archive(path: str | os.PathLike[str] | io.BufferedIOBase) -> Iterator[zipfile.ZipFile]:
    """The saved zip, read only; an open file is put back at its position afterwards."""
    source: Any = path if isinstance(path, io.BufferedIOBase) else _locate(path)
    position = source.tell() if isinstance(source, io.BufferedIOBase) else None
    try:
        with zipfile.ZipFile(source) as archive:
            yield archive
    except (zipfile.BadZipFile, EOFError) as exc:
        raise CheckpointError(
            f"{_describe(path)} is not a readable zip archive ({exc}): it is empty, truncated or not a saved SB3 / "
            "sb3-cfp model. Load an intact copy (a Checkpoint callback keeps the previous file)"
        ) from exc
    finally:
        if position is not None:
            source.seek(position)


def _read_member(archive: zipfile.ZipFile, name: str, path: Any) -> bytes:
    try:
        return archive.read(name)
    except KeyError:
        raise CheckpointError(
            f"{_describe(path)} has no {name!r} member (it holds {sorted(archive.namelist())}): it is not a complete "
            "saved model, or was written by another tool"
        ) from None
    except (zipfile.BadZipFile, OSError, EOFError, zlib.error) as exc:
        message = f"{_describe(path)}: its {name!r} member is damaged ({exc}); load an intact copy"
        raise CheckpointError(message) from exc


def _read_data(path: str | os.PathLike[str] | io.BufferedIOBase) -> dict[str, Any]:
    """The JSON ``data`` member of a saved model (parameters are not read)."""
    with _open_archive(path) as archive:
        raw = _read_member(archive, "data", path)
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(
            f"{_describe(path)}: its 'data' member is not JSON text ({exc}); the file is damaged or was not written "
            "by SB3 / sb3-cfp"
        ) from exc
    if not isinstance(data, dict):
        raise CheckpointError(
            f"{_describe(path)}: its 'data' member holds a JSON {type(data).__name__}, not the JSON object SB3 writes; "
            "the file is damaged or was not written by SB3 / sb3-cfp"
        )
    return data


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


def _check_header(header: Any, data: dict[str, Any], path: Any) -> dict[str, Any]:
    if header is None:
        raise CheckpointError(f"{_describe(path)} was saved by {_saved_by(data)}, not by sb3-cfp {__version__}")
    if not isinstance(header, dict):
        raise CheckpointError(f"{_describe(path)}: its sb3-cfp header is a {type(header).__name__}, not a mapping")
    wrong = [
        f"{name} ({'missing' if name not in header else f'{header[name]!r}'}; expected {kind.__name__})"
        for name, kind in HEADER_FIELDS.items()
        if not isinstance(header.get(name), kind) or isinstance(header.get(name), bool)
    ]
    if wrong:
        raise CheckpointError(
            f"{_describe(path)}: its sb3-cfp header has invalid fields: {', '.join(wrong)}; the file is damaged"
        )
    if header["format"] > FORMAT_VERSION:
        raise CheckpointError(
            f"{_describe(path)} was saved by sb3-cfp {header['version']} in file format {header['format']}, newer "
            f"than sb3-cfp {__version__} reads (format {FORMAT_VERSION}): upgrade sb3-cfp (pip install -U sb3-cfp) "
            "to load it"
        )
    if header["format"] != FORMAT_VERSION:
        raise CheckpointError(
            f"{_describe(path)} was saved by sb3-cfp {header['version']} in file format {header['format']}; "
            f"sb3-cfp {__version__} reads format {FORMAT_VERSION} only. Load it with the version that saved it"
        )
    return header


def read_checkpoint_header(path: str | os.PathLike[str] | io.BufferedIOBase) -> dict[str, Any]:
    """The header of a file saved by this version's format.

    :param path: a saved model
    :raises CheckpointError: when the file is damaged (not a zip, no JSON ``data``, a bad header) or was not written
        by sb3-cfp in this format (plain SB3, older or newer sb3-cfp, ...)
    :raises FileNotFoundError: when there is no file at ``path``
    """
    data = _read_data(path)
    return _check_header(data.get(HEADER_KEY), data, path)


def _is_torch_file(content: bytes) -> bool:
    """Whether ``content`` is a file of ``torch.save`` (a zip archive with a ``data.pkl`` record)."""
    try:
        with zipfile.ZipFile(io.BytesIO(content)) as inner:
            return any(name.endswith("data.pkl") for name in inner.namelist())
    except zipfile.BadZipFile:
        return False


def check_saved_file(path: str | os.PathLike[str] | io.BufferedIOBase) -> dict[str, Any]:
    """Check the layout of a saved sb3-cfp model before SB3 reads it, and return its header.

    Checked: the zip archive, the ``data`` member (JSON object, :data:`REQUIRED_DATA_KEYS`), the header, and one
    intact ``torch.save`` file per :data:`SAVED_TORCH_ATTRIBUTES`.

    :param path: a saved model
    :raises CheckpointError: naming the file and what is wrong with it
    """
    data = _read_data(path)
    header = _check_header(data.get(HEADER_KEY), data, path)
    missing = [key for key in REQUIRED_DATA_KEYS if not isinstance(data.get(key), dict)]
    if missing:
        raise CheckpointError(
            f"{_describe(path)}: its 'data' member lacks {missing}, which SB3 needs to rebuild the model and check "
            "the env; the file is damaged"
        )
    with _open_archive(path) as archive:
        for name in (f"{attribute}.pth" for attribute in SAVED_TORCH_ATTRIBUTES):
            if not _is_torch_file(_read_member(archive, name, path)):
                raise CheckpointError(
                    f"{_describe(path)}: its {name!r} member is not a torch.save file (damaged, or replaced by "
                    "another file); load an intact copy"
                )
    return header


@contextlib.contextmanager
def loading_errors(path: str | os.PathLike[str] | io.BufferedIOBase) -> Iterator[None]:
    """Turn what SB3's ``load`` raises for a file that does not fit (the env, or its own networks) into a
    :class:`CheckpointError` naming the file; other errors pass unchanged.

    :param path: the file being loaded
    """
    try:
        yield
    except ValueError as exc:
        if "spaces do not match" not in str(exc):
            raise
        raise CheckpointError(
            f"{_describe(path)} does not fit the env it is loaded with: {exc}. Pass an env with the spaces it was "
            "trained on (or env=None to predict only)"
        ) from exc
    except pickle.UnpicklingError as exc:
        raise CheckpointError(
            f"{_describe(path)}: a torch member holds objects other than tensors and plain containers, which are not "
            f"loaded ({str(exc).splitlines()[0]}); the file was not written by sb3-cfp"
        ) from exc
    except RuntimeError as exc:
        if "state_dict" not in str(exc):
            raise
        raise CheckpointError(
            f"{_describe(path)}: its weights do not fit the networks its saved settings describe "
            f"({str(exc).splitlines()[0]} ...); the members were mixed from different models or damaged"
        ) from exc
    except KeyError as exc:  # SB3 reads params["policy.optimizer"] when an optimiser state does not fit
        raise CheckpointError(
            f"{_describe(path)}: its optimiser states do not fit its networks (missing {exc}); the members were "
            "mixed from different models or damaged"
        ) from exc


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
            f"{_describe(path)} was saved by {saved}, not {cls.__name__}: load it with {saved}.load(...) or "
            f"sb3_cfp.load(...).{hint}"
        )


def zip_path(path: str | os.PathLike[str]) -> pathlib.Path:
    """The file SB3 writes for ``path`` (``.zip`` appended when the name has no suffix).

    :param path: the path given to ``save``
    """
    location = pathlib.Path(path)
    return location if location.suffix else location.with_suffix(".zip")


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
