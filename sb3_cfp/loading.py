"""Load a saved model without naming its class, and resume a run from its checkpoints.

``sb3_cfp.load(path)`` reads the header every sb3-cfp file carries (its class, package version and file format) and
calls that class's ``load``. ``sb3_cfp.load_checkpoint(save_dir)`` does the same for the newest checkpoint of a
:class:`~sb3_cfp.common.callbacks.Checkpoint` callback and puts back the replay buffer saved beside it.
"""

from __future__ import annotations

import io
import os
import pathlib
from typing import Any

from sb3_cfp import registry
from sb3_cfp.common.callbacks import latest_checkpoint, replay_buffer_name
from sb3_cfp.common.checkpoints import CheckpointError, checkpoint_class_name


def load(path: str | os.PathLike[str] | io.BufferedIOBase, **kwargs: Any) -> Any:
    """Load a model saved by any of the eight algorithms, as the class that saved it.

    :param path: the saved zip
    :param kwargs: arguments of the class's ``load`` (``env=...``, ``device=...``, ``dataset=...``, ...)
    :raises CheckpointError: for a file of plain SB3, of another sb3-cfp file format, or of an unknown class
    """
    class_name = checkpoint_class_name(path)
    entry = registry.entry_of_class(class_name)
    if entry is None:
        raise CheckpointError(
            f"{os.fspath(path)!r} was saved by {class_name}, which is not one of the eight sb3-cfp classes"
        )
    return entry.load().load(path, **kwargs)


def load_checkpoint(
    save_dir: str | os.PathLike[str], prefix: str = "checkpoint", replay_buffer: bool = True, **kwargs: Any
) -> Any:
    """The newest checkpoint in ``save_dir``, loaded with its class, with its replay buffer when one was saved.

    Continue it with ``learn(remaining_steps, reset_num_timesteps=False)``: the offline and warm-up phases resume
    exactly where they stopped; online, the saved transitions and step count are kept (the env starts a new episode).

    :param save_dir: the directory of a :class:`~sb3_cfp.common.callbacks.Checkpoint` callback
    :param prefix: its name prefix
    :param replay_buffer: load the replay buffer saved beside the checkpoint, if there is one
    :param kwargs: arguments of ``load`` (``env=...``, ...)
    :raises FileNotFoundError: when the directory holds no checkpoint
    """
    path = latest_checkpoint(save_dir, prefix)
    if path is None:
        raise FileNotFoundError(f"no checkpoint named {prefix}_*.zip in {os.fspath(save_dir)!r}")
    model = load(path, **kwargs)
    buffer = replay_buffer_name(path)
    if replay_buffer and buffer.is_file():
        model.load_replay_buffer(buffer)
    model.last_checkpoint = str(pathlib.Path(path))
    return model
