"""Checkpoints of a run: the library's one checkpoint folder (:func:`sb3_cfp.common.checkpoints.save_checkpoint`),
loaded as the run's algorithm.

A run's checkpoints are folders ``<phase index>-<phase>-<count>`` under ``<run>/checkpoints/`` (e.g.
``2-online-000000005000``), each with ``model.zip``, ``meta.json`` (the run's records so far, saved in the same
atomic step as the model) and, online, ``online_buffer.npz`` (the filled online rows only: the offline data are
reloaded from the dataset). Inside the offline phase and the warm-up they are taken by the
:class:`~sb3_cfp.common.callbacks.Checkpoint` callback the runner attaches to the phase driver; online by the
runner's own hook, at its evaluation points. Loading goes through :func:`sb3_cfp.load` (:func:`load_model`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sb3_cfp.common.checkpoint_folder import (
    BUFFER_FIELDS,
    checkpoint_name,
    latest_checkpoint,
    list_checkpoints,
    online_buffer_state,
    read_meta,
    restore_checkpoint_buffer,
    restore_online_buffer,
    save_checkpoint,
    write_json,
)

__all__ = [
    "BUFFER_FIELDS",
    "discard_checkpoints",
    "checkpoint_name",
    "latest_checkpoint",
    "list_checkpoints",
    "load_checkpoint",
    "load_model",
    "online_buffer_state",
    "read_meta",
    "restore_online_buffer",
    "rng_state",
    "save_checkpoint",
    "set_rng_state",
    "write_json",
]


def rng_state() -> dict[str, Any]:
    """The states of the torch, numpy (global) and Python ``random`` generators (the library's capture)."""
    from sb3_cfp.common.checkpoints import capture_rng_state

    return capture_rng_state(None)


def set_rng_state(state: dict[str, Any]) -> None:
    """Restore what :func:`rng_state` returned.

    :param state: the saved states
    """
    from sb3_cfp.common.checkpoints import restore_rng_state

    restore_rng_state(state, None)


def load_model(path: str | Path, algo: str, env: Any, **kwargs: Any) -> Any:
    """Load a saved model with :func:`sb3_cfp.load` (its random state included) and check it is of ``algo``.

    :param path: the ``.zip`` file
    :param algo: RL Zoo key the saved model must belong to
    :param env: the environment to attach
    :param kwargs: attributes to set before the model is set up (SB3 ``load`` semantics)
    :raises CheckpointError: when the file is damaged, does not fit ``env`` or holds another variant
    """
    from sb3_cfp import registry
    from sb3_cfp.common.checkpoints import CheckpointError
    from sb3_cfp.loading import load

    model = load(path, env=env, **kwargs)
    expected = registry.entry(algo).class_name
    if type(model).__name__ != expected:
        raise CheckpointError(f"{path} holds a {type(model).__name__} model, expected {expected} ({algo!r})")
    return model


def load_checkpoint(checkpoint: str | Path, algo: str, env: Any, **kwargs: Any) -> Any:
    """Load a checkpoint: the model (with ``kwargs`` and its saved random state), then its online buffer rows.

    :param checkpoint: the checkpoint folder
    :param algo: RL Zoo key of the saved model's class
    :param env: the environment to attach
    :param kwargs: attributes to set before the model is set up (SB3 ``load`` semantics)
    """
    folder = Path(checkpoint)
    model = load_model(folder / "model.zip", algo, env, **kwargs)
    restore_checkpoint_buffer(model, folder)
    return model


def discard_checkpoints(run_folder: str | Path) -> None:
    """Remove the checkpoints of a finished run (its model and records stay).

    A run removes them when it ends; a driver killed between the run's end and that removal leaves them behind, and
    the next driver removes them when it finds the run finished. A failure to remove is reported, not raised: the run
    itself is done.

    :param run_folder: the run's folder (its checkpoints are in ``checkpoints/``)
    """
    import shutil
    import warnings

    path = Path(run_folder) / "checkpoints"
    if not path.exists():
        return
    try:
        shutil.rmtree(path)
    except OSError as exc:
        warnings.warn(f"could not remove the checkpoints of the finished run in {path}: {exc}", stacklevel=2)
