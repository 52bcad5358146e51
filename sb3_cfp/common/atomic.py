"""Atomic file writes: a temporary file in the target's folder, flushed to disk, renamed into place, and the folder
flushed too, so that a crash or a power loss leaves either the previous file or the new one, never a part.

Standard library only: the experiments' driver, which never imports torch, and the toy write through it too.
"""

from __future__ import annotations

import io
import json
import os
import pathlib
from collections.abc import Callable
from typing import Any


def fsync_folder(folder: str | os.PathLike[str]) -> None:
    """Flush a folder's entries (a rename into it) to disk. POSIX only: elsewhere a folder cannot be opened, and
    the rename is as durable as the file system makes it.

    :param folder: the folder
    :raises OSError: naming the folder
    """
    if os.name != "posix":
        return
    try:
        descriptor = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)
    except OSError as exc:
        raise OSError(exc.errno, f"flushing the folder {str(folder)!r} to disk failed ({exc.strerror or exc})") from exc


def write_atomic(path: str | os.PathLike[str], write: Callable[[io.BufferedWriter], None]) -> pathlib.Path:
    """Write a file through a temporary file in the same directory, flushed to disk, then rename it into place.

    A process killed in the middle leaves the previous file intact (and at worst a hidden ``.tmp`` file). A write
    that fails (a full disk, a file size limit) removes the temporary file and leaves the previous file as it was.
    After the rename the folder is flushed as well (:func:`fsync_folder`), so the new name survives a power loss.

    :param path: the target
    :param write: writes the content into the open binary file it is given
    :return: the target path
    :raises OSError: (with the original ``errno``) naming the file and saying that the previous one is kept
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
    except OSError as exc:
        kept = "the previous file is unchanged" if target.exists() else "no earlier file existed"
        raise OSError(exc.errno, f"writing {str(target)!r} failed ({exc.strerror or exc}); {kept}") from exc
    finally:
        tmp.unlink(missing_ok=True)
    fsync_folder(target.parent)
    return target


def write_json(path: str | os.PathLike[str], data: Any, indent: int = 2, allow_nan: bool = True) -> pathlib.Path:
    """Write ``data`` as JSON (keys in their order, ``indent`` spaces, a final newline) with :func:`write_atomic`.

    The text is built before the file is opened, so data that cannot be serialised leaves the previous file as it
    was.

    :param path: the target
    :param data: JSON-compatible data
    :param indent: spaces per nesting level
    :param allow_nan: write NaN and infinities as ``NaN`` / ``Infinity`` (not JSON); ``False``: refuse them
    :return: the target path
    :raises TypeError: for data JSON cannot hold
    :raises ValueError: for NaN or infinities with ``allow_nan=False``
    """
    payload = (json.dumps(data, indent=indent, allow_nan=allow_nan) + "\n").encode()
    return write_atomic(path, lambda handle: handle.write(payload))
