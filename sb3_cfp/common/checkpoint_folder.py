"""The one checkpoint layout of the library: a folder per checkpoint, the same for the
:class:`~sb3_cfp.common.callbacks.Checkpoint` callback, RL Zoo's phase checkpoints and the experiments runner.

A checkpoint is a folder ``<phase index>-<phase>-<count>`` (e.g. ``0-offline-000000200000``: 200k offline updates;
``2-online-000000005000``: 5000 online env steps), written under a temporary name and renamed when complete, so a
run killed while saving leaves the previous checkpoint intact. Names sort in the order the checkpoints were taken.
It holds

- ``model.zip``: ``model.save()``: weights, optimiser states, phase and update counters, and the random state
  (torch, numpy and Python generators, the replay buffer's sampler) that ``sb3_cfp.load`` puts back, so that the
  offline phase and the warm-up continue bit for bit as if the run had not stopped;
- ``online_buffer.npz`` (online checkpoints): the filled rows of the online replay ring; the offline data are
  reloaded from the dataset, not stored again;
- ``meta.json``: the phase and counters, and the caller's records so far (``extra``: a run's evaluations and
  compute), saved with the model so that a resumed run continues its records from the same point.

An online phase resumed from a checkpoint is not bit-identical to an uninterrupted one: the environment's
simulator state cannot be saved, so the resumed run starts a new episode (the newest stored transition is marked
as a time-limit truncation, so no action chunk spans the two episodes).

The module imports neither torch nor SB3 (the experiments runner's command line stays light); what it needs of them
is imported when called.
"""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import time
import zipfile
import zlib
from typing import Any

import numpy as np

from sb3_cfp.common.atomic import write_json
from sb3_cfp.common.phases import PHASE_ORDER, Phase

MODEL_FILE = "model.zip"
BUFFER_FILE = "online_buffer.npz"
META_FILE = "meta.json"
BUFFER_FIELDS: tuple[str, ...] = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
"""The arrays of the online replay ring that an online checkpoint stores (with ``pos`` and ``full``)."""


def checkpoint_name(phase: str, count: int) -> str:
    """Folder name of a checkpoint; names sort in the order the checkpoints were taken.

    :param phase: 'offline', 'warmup' or 'online' (the phase the count belongs to)
    :param count: offline / warm-up updates, or online env steps
    """
    return f"{PHASE_ORDER.index(Phase(phase))}-{phase}-{count:012d}"


def checkpoint_position(model: Any) -> tuple[str, int]:
    """The phase and count a checkpoint of ``model`` is named after: the updates of the phase in progress, online
    env steps, or -- between phases -- the updates of the phase that has just ended.

    :param model: a flow algorithm
    """
    state = model.phase_state
    phase = state.phase
    if phase is Phase.WARMUP and not state.critic_reset:  # the warm-up has not started: the offline phase just ended
        phase = Phase.OFFLINE
    elif phase is Phase.ONLINE and model.num_timesteps == 0:
        phase = Phase.WARMUP if model.paradigm == "cfp" and state.critic_reset else Phase.OFFLINE
    if phase is Phase.ONLINE:
        return str(phase), int(model.num_timesteps)
    return str(phase), int(state.updates(phase))


def list_checkpoints(save_dir: str | os.PathLike[str]) -> list[pathlib.Path]:
    """The complete checkpoints under ``save_dir``, oldest first.

    :param save_dir: the checkpoint folder
    """
    folder = pathlib.Path(save_dir)
    if not folder.is_dir():
        return []
    found = [p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".") and (p / META_FILE).is_file()]
    return sorted(found, key=lambda p: p.name)


def latest_checkpoint(save_dir: str | os.PathLike[str]) -> pathlib.Path | None:
    """The newest complete checkpoint under ``save_dir``, or None.

    :param save_dir: the checkpoint folder
    """
    found = list_checkpoints(save_dir)
    return found[-1] if found else None


def save_checkpoint(
    model: Any,
    save_dir: str | os.PathLike[str],
    keep_last: int | None = 1,
    extra: dict[str, Any] | None = None,
    online_buffer: bool = True,
) -> pathlib.Path:
    """Save a checkpoint of ``model`` atomically and delete all but the ``keep_last`` newest.

    :param model: a flow algorithm
    :param save_dir: the checkpoint folder (created if needed)
    :param keep_last: checkpoints to keep (>= 1; None: all)
    :param extra: JSON data stored in the checkpoint's ``meta.json`` (e.g. a run's records so far)
    :param online_buffer: store the online replay rows (once there are online steps)
    :return: the checkpoint folder
    :raises OSError: when it cannot be written (the previous checkpoint is kept and named)
    """
    folder = pathlib.Path(save_dir)
    folder.mkdir(parents=True, exist_ok=True)
    final = folder / checkpoint_name(*checkpoint_position(model))
    tmp = folder / f".tmp-{final.name}-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        model.save(tmp / MODEL_FILE)
        if online_buffer and model.num_timesteps > 0:
            np.savez(tmp / BUFFER_FILE, **online_buffer_state(model.replay_buffer))
        meta = {
            "phase": str(model.phase),
            "offline_updates": int(model.offline_updates),
            "warmup_updates": int(model.warmup_updates),
            "num_timesteps": int(model.num_timesteps),
            "saved_at": time.time(),
            "extra": extra or {},
        }
        write_json(tmp / META_FILE, meta)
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
    if keep_last is not None:
        for old in list_checkpoints(folder)[: -max(1, keep_last)]:
            shutil.rmtree(old, ignore_errors=True)
    return final


def read_meta(checkpoint: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``meta.json`` of a checkpoint.

    :param checkpoint: the checkpoint folder
    :raises CheckpointError: when it is not a JSON object with the caller's records (``extra``)
    """
    from sb3_cfp.common.checkpoints import CheckpointError

    path = pathlib.Path(checkpoint) / META_FILE
    try:
        meta = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{str(path)!r} cannot be read as JSON ({exc}): the checkpoint is damaged") from exc
    if not isinstance(meta, dict) or not isinstance(meta.get("extra"), dict):
        raise CheckpointError(f"{str(path)!r} is not a checkpoint's meta record (no 'extra' mapping): it is damaged")
    return meta


def restore_checkpoint_buffer(model: Any, checkpoint: str | os.PathLike[str]) -> None:
    """Put the online replay rows of a checkpoint (if it stored any) into ``model``'s replay buffer.

    :param model: the model loaded from the checkpoint's ``model.zip``
    :param checkpoint: the checkpoint folder
    :raises CheckpointError: when ``online_buffer.npz`` is damaged or not an online buffer
    """
    from sb3_cfp.common.checkpoints import CheckpointError

    buffer_file = pathlib.Path(checkpoint) / BUFFER_FILE
    if not buffer_file.is_file():
        return
    try:
        with np.load(buffer_file, allow_pickle=False) as data:
            state = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise CheckpointError(f"{str(buffer_file)!r} is not a readable .npz file ({exc}): damaged") from exc
    missing = sorted({*BUFFER_FIELDS, "pos", "full"} - set(state))
    if missing:
        raise CheckpointError(f"{str(buffer_file)!r} lacks {missing}: it is not an online buffer checkpoint")
    restore_online_buffer(model.replay_buffer, state)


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
