"""Checkpoints of a run: the model, the random-number generators and the online part of the replay buffer.

A checkpoint is a folder ``<phase index>-<phase>-<count>`` (e.g. ``2-online-000000005000``: 5000 online env
steps), written under a temporary name and renamed when complete, so a run killed while saving leaves the
previous checkpoint intact. It holds

- ``model.zip``: ``model.save()``: weights, optimiser states, phase and update counters, and the random state
  (torch, numpy and Python generators, the replay buffer's sampler) that ``sb3_cfp.load`` puts back, so that the
  offline phase and the warm-up continue bit for bit as if the run had not stopped;
- ``online_buffer.npz``: the filled rows of the online replay ring (online checkpoints only; the offline data
  are reloaded from the dataset, not stored again);
- ``meta.json``: the phase and counters, and the run's records so far (evaluations, compute), saved together with
  the model so that a resumed run continues its records from the same point.

An online phase resumed from a checkpoint is not bit-identical to an uninterrupted one: the environment's
simulator state cannot be saved, so the resumed run starts a new episode (the newest stored transition is marked
as a time-limit truncation, so no action chunk spans the two episodes).

Why not :class:`sb3_cfp.common.callbacks.Checkpoint`: the runner drives the phases itself (slices of
``pretrain`` / ``reset_critic_and_warmup`` and one ``learn``), its records must be saved in the same atomic step
as the model, and an online checkpoint here stores only the filled online rows, where ``save_replay_buffer`` pickles
the whole buffer, offline dataset included. Loading goes through :func:`sb3_cfp.load` (:func:`load_model`).
"""

from __future__ import annotations

import json
import os
import shutil
import time
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from sb3_cfp.common.atomic import write_json

PHASE_ORDER: tuple[str, ...] = ("offline", "warmup", "online")
BUFFER_FIELDS: tuple[str, ...] = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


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


def checkpoint_name(phase: str, count: int) -> str:
    """Folder name of a checkpoint; names sort in the order the checkpoints were taken.

    :param phase: 'offline', 'warmup' or 'online' (the phase the count belongs to)
    :param count: offline / warm-up updates, or online env steps
    """
    return f"{PHASE_ORDER.index(phase)}-{phase}-{count:012d}"


def list_checkpoints(save_dir: str | Path) -> list[Path]:
    """The complete checkpoints under ``save_dir``, oldest first.

    :param save_dir: the checkpoint folder
    """
    folder = Path(save_dir)
    if not folder.is_dir():
        return []
    found = [p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".") and (p / "meta.json").is_file()]
    return sorted(found, key=lambda p: p.name)


def latest_checkpoint(save_dir: str | Path) -> Path | None:
    """The newest complete checkpoint under ``save_dir``, or None.

    :param save_dir: the checkpoint folder
    """
    found = list_checkpoints(save_dir)
    return found[-1] if found else None


def _phase_count(model: Any) -> tuple[str, int]:
    phase = str(model.phase)
    if phase == "offline":
        return phase, int(model.offline_updates)
    if phase == "warmup":
        return phase, int(model.warmup_updates)
    if model.num_timesteps == 0:  # a pre-online phase just ended: name the checkpoint after it
        if model.paradigm == "cfp" and model.critic_reset_done:
            return "warmup", int(model.warmup_updates)
        return "offline", int(model.offline_updates)
    return "online", int(model.num_timesteps)


def save_checkpoint(model: Any, save_dir: str | Path, keep_last: int = 1, extra: dict[str, Any] | None = None) -> Path:
    """Save a checkpoint of ``model`` atomically and delete all but the ``keep_last`` newest.

    :param model: a flow algorithm
    :param save_dir: the checkpoint folder (created if needed)
    :param keep_last: checkpoints to keep (>= 1)
    :param extra: JSON data stored in the checkpoint's ``meta.json`` (the run's records so far)
    :return: the checkpoint folder
    """
    folder = Path(save_dir)
    folder.mkdir(parents=True, exist_ok=True)
    phase, count = _phase_count(model)
    final = folder / checkpoint_name(phase, count)
    tmp = folder / f".tmp-{final.name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        model.save(tmp / "model.zip")
        if model.num_timesteps > 0:
            np.savez(tmp / "online_buffer.npz", **online_buffer_state(model.replay_buffer))
        meta = {
            "phase": str(model.phase),
            "offline_updates": int(model.offline_updates),
            "warmup_updates": int(model.warmup_updates),
            "num_timesteps": int(model.num_timesteps),
            "saved_at": time.time(),
            "extra": extra or {},
        }
        write_json(tmp / "meta.json", meta)
    except OSError as exc:  # a full disk or a file size limit: the previous checkpoint stays the newest
        shutil.rmtree(tmp, ignore_errors=True)
        previous = latest_checkpoint(folder)
        kept = f"the previous checkpoint {previous.name} is kept" if previous else "no earlier checkpoint exists"
        raise OSError(
            exc.errno, f"checkpoint {final.name} could not be written in {str(folder)!r} ({exc}); {kept}"
        ) from exc
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    for old in list_checkpoints(folder)[: -max(1, keep_last)]:
        shutil.rmtree(old, ignore_errors=True)
    return final


def read_meta(checkpoint: str | Path) -> dict[str, Any]:
    """The ``meta.json`` of a checkpoint.

    :param checkpoint: the checkpoint folder
    :raises CheckpointError: when it is not a JSON object with the run's records (``extra``)
    """
    from sb3_cfp.common.checkpoints import CheckpointError

    path = Path(checkpoint) / "meta.json"
    try:
        meta = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{str(path)!r} cannot be read as JSON ({exc}): the checkpoint is damaged") from exc
    if not isinstance(meta, dict) or not isinstance(meta.get("extra"), dict):
        raise CheckpointError(f"{str(path)!r} is not a checkpoint's meta record (no 'extra' mapping): it is damaged")
    return meta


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
    buffer_file = folder / "online_buffer.npz"
    if buffer_file.is_file():
        from sb3_cfp.common.checkpoints import CheckpointError

        try:
            with np.load(buffer_file, allow_pickle=False) as data:
                state = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
            raise CheckpointError(f"{str(buffer_file)!r} is not a readable .npz file ({exc}): damaged") from exc
        missing = sorted({*BUFFER_FIELDS, "pos", "full"} - set(state))
        if missing:
            raise CheckpointError(f"{str(buffer_file)!r} lacks {missing}: it is not an online buffer checkpoint")
        restore_online_buffer(model.replay_buffer, state)
    return model


def online_buffer_state(buffer: Any) -> dict[str, np.ndarray]:
    """The filled rows of the online ring of a replay buffer, plus ``pos`` and ``full``.

    :param buffer: an SB3 replay buffer
    """
    rows = buffer.buffer_size if buffer.full else buffer.pos
    state = {name: np.asarray(getattr(buffer, name)[:rows]) for name in BUFFER_FIELDS}
    state["pos"] = np.asarray(buffer.pos)
    state["full"] = np.asarray(buffer.full)
    return state


def restore_online_buffer(buffer: Any, state: dict[str, np.ndarray]) -> None:
    """Put saved online rows back into a fresh buffer and close the newest open episode as a truncation.

    The resumed run resets its env, so the newest stored transition would otherwise run straight into the first
    step of another episode.

    :param buffer: an SB3 replay buffer of at least the saved size
    :param state: what :func:`online_buffer_state` returned
    """
    rows = state["rewards"].shape[0]
    if rows > buffer.buffer_size:
        raise ValueError(f"the checkpoint holds {rows} online rows, the buffer only {buffer.buffer_size}")
    for name in BUFFER_FIELDS:
        getattr(buffer, name)[:rows] = state[name]
    buffer.pos = int(state["pos"])
    buffer.full = bool(state["full"])
    if rows:
        newest = (buffer.pos - 1) % buffer.buffer_size
        open_episode = buffer.dones[newest] == 0
        if getattr(buffer, "handle_timeout_termination", False):
            buffer.timeouts[newest][open_episode] = 1.0
        buffer.dones[newest][open_episode] = 1.0
