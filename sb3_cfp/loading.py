"""Load a saved model without naming its class, and resume a run from its checkpoints.

``sb3_cfp.load(path)`` reads the header every sb3-cfp file carries (its class, package version and file format) and
calls that class's ``load``. ``sb3_cfp.load_checkpoint(save_dir)`` does the same for the newest checkpoint folder
under ``save_dir`` (:mod:`sb3_cfp.common.checkpoint_folder`: of a :class:`~sb3_cfp.common.callbacks.Checkpoint`
callback, RL Zoo's phase checkpoints or a run of the experiments runner) and puts back its online replay rows.
"""

from __future__ import annotations

import io
import os
import pathlib
from typing import Any

from sb3_cfp import registry
from sb3_cfp.common.checkpoint_folder import MODEL_FILE, latest_checkpoint, restore_checkpoint_buffer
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


def load_checkpoint(save_dir: str | os.PathLike[str], replay_buffer: bool = True, **kwargs: Any) -> Any:
    """The newest checkpoint in ``save_dir``, loaded with its class, with its online replay rows when it has them.

    Continue it with ``learn(remaining_steps, reset_num_timesteps=False)``: the offline and warm-up phases resume
    exactly where they stopped; online, the saved transitions and step count are kept (the env starts a new episode).

    :param save_dir: the directory of the checkpoint folders (e.g. of a
        :class:`~sb3_cfp.common.callbacks.Checkpoint` callback)
    :param replay_buffer: put back the online replay rows saved in the checkpoint, if there are any
    :param kwargs: arguments of ``load`` (``env=...``, ...)
    :raises FileNotFoundError: when the directory holds no checkpoint folder (naming any model files of an earlier
        layout it holds, which :func:`load` reads)
    """
    folder = latest_checkpoint(save_dir)
    if folder is None:
        older = sorted(p.name for p in pathlib.Path(save_dir).glob("*.zip"))
        hint = f"; it holds model files {older}: load one with sb3_cfp.load(path)" if older else ""
        raise FileNotFoundError(f"no checkpoint folder (<i>-<phase>-<count>/) in {os.fspath(save_dir)!r}{hint}")
    model = load(folder / MODEL_FILE, **kwargs)
    if replay_buffer:
        restore_checkpoint_buffer(model, folder)
    model.last_checkpoint = str(folder)
    return model
