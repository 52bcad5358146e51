"""Saving and loading of the flow algorithms: class-aware files, exact resume and CFP's ``from_pretrained``.

:class:`FlowPersistence` is mixed into :class:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm` ahead of SB3's
``OffPolicyAlgorithm``, whose ``save`` / ``load`` it extends: a file records its class, the package version and the
random state of the process (:mod:`sb3_cfp.common.checkpoints`), is written atomically, and is refused with an
explanation when it was saved by another class or is damaged.
"""

from __future__ import annotations

import io
import os
import pathlib
from collections.abc import Iterable
from typing import Any, TypeVar

import torch as th
from stable_baselines3.common.type_aliases import GymEnv

from sb3_cfp.common.atomic import write_atomic
from sb3_cfp.common.buffers import ChunkReplayBuffer
from sb3_cfp.common.checkpoints import (
    SAVED_TORCH_ATTRIBUTES,
    CheckpointError,
    capture_rng_state,
    check_checkpoint_class,
    check_saved_file,
    checkpoint_class_name,
    checkpoint_family,
    checkpoint_header,
    loading_errors,
    restore_buffer_rng_state,
    restore_rng_state,
    zip_path,
)
from sb3_cfp.common.phases import Phase, PhaseState

SelfPersistent = TypeVar("SelfPersistent", bound="FlowPersistence")


class FlowPersistence:
    """``save`` / ``load`` / ``from_pretrained`` of the flow algorithms (a mixin of
    :class:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm`, before SB3's ``OffPolicyAlgorithm``)."""

    paradigm: str
    default_warmup_steps: int

    def _excluded_save_params(self) -> list[str]:
        excluded = ["actor_bc_flow", "actor_onestep", "critic", "critic_target", "_phase_callback", "_compiled_update"]
        # last_checkpoint is a path on the machine that trained the model: the file may be moved, the path not
        return [*super()._excluded_save_params(), *excluded, "last_checkpoint"]

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """Save the model, atomically when ``path`` is a file name (a temporary file renamed into place).

        The file records its class, the sb3-cfp version and the random state of the process (torch, numpy, the
        replay buffer's sampler), so that :meth:`load` can refuse a wrong class and a resumed run continues
        bit-identically (on CPU).

        :param path: a file name or an open binary file
        :param exclude: attributes not to save (SB3 semantics)
        :param include: attributes to save although excluded by default (SB3 semantics)
        """
        self._checkpoint_header = checkpoint_header(type(self).__name__, self.family())
        self._rng_state = capture_rng_state(getattr(self, "replay_buffer", None))
        if isinstance(path, io.BufferedIOBase):
            super().save(path, exclude, include)
            return
        write_atomic(zip_path(path), lambda handle: super(FlowPersistence, self).save(handle, exclude, include))

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """SB3's ``save_replay_buffer``, atomically when ``path`` is a file name.

        :param path: a file name (``.pkl`` appended when it has no suffix) or an open binary file
        """
        if isinstance(path, io.BufferedIOBase):
            super().save_replay_buffer(path)
            return
        target = pathlib.Path(path)
        target = target if target.suffix else target.with_suffix(".pkl")
        write_atomic(target, lambda handle: super(FlowPersistence, self).save_replay_buffer(handle))

    @classmethod
    def family(cls) -> str:
        """The algorithm family of the class (``fql``, ``qc``, ``qcfql``, ``qcfql_nstep``): the package it lives in."""
        parts = cls.__module__.split(".")
        return parts[-2] if len(parts) > 1 else parts[0]

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfPersistent],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        restore_rng: bool = True,
        **kwargs: Any,
    ) -> SelfPersistent:
        """Load a model saved by this class (SB3's ``load``; ``kwargs`` override saved attributes).

        :param path: the saved zip
        :param env: the environment to continue on (its spaces must match)
        :param device: torch device
        :param custom_objects: SB3 semantics
        :param print_system_info: SB3 semantics
        :param force_reset: reset the env before the next ``learn()`` (SB3 semantics)
        :param restore_rng: put back the torch / numpy / buffer random state saved in the file, so that training
            continues exactly as the saved run would have (the default); False keeps SB3's reseeding with ``seed``
        :param kwargs: attributes to change, e.g. ``dataset=...``, ``warmup_steps=...``
        :raises CheckpointError: when the file was saved by another class, another file format or plain SB3, is
            damaged (its layout, a member's format, its header), or does not fit ``env``
        """
        check_checkpoint_class(path, cls)
        return cls._load_unchecked(
            path, env, device, custom_objects, print_system_info, force_reset, restore_rng, kwargs
        )

    @classmethod
    def _load_unchecked(
        cls: type[SelfPersistent],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None,
        device: th.device | str,
        custom_objects: dict[str, Any] | None,
        print_system_info: bool,
        force_reset: bool,
        restore_rng: bool,
        kwargs: dict[str, Any],
    ) -> SelfPersistent:
        check_saved_file(path)
        warmup = {name: kwargs.pop(name) for name in ("warmup_steps", "warmup_q_loss") if name in kwargs}
        with loading_errors(path):
            model = super().load(
                path,
                env=env,
                device=device,
                custom_objects=custom_objects,
                print_system_info=print_system_info,
                force_reset=force_reset,
                **kwargs,
            )
        state = getattr(model, "_rng_state", None)
        if restore_rng and state is not None:
            restore_rng_state(state, model.replay_buffer)
        model.set_warmup(warmup.get("warmup_steps"), warmup.get("warmup_q_loss"))
        return model

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """SB3's ``load_replay_buffer``; the buffer's sampler continues from the state saved with the model.

        :param path: the pickled buffer
        :param truncate_last_traj: SB3 semantics (only used with ``HerReplayBuffer``)
        """
        super().load_replay_buffer(path, truncate_last_traj)
        if not isinstance(self.replay_buffer, ChunkReplayBuffer):
            raise TypeError(f"{path!r} holds a {type(self.replay_buffer).__name__}, not a ChunkReplayBuffer")
        state = getattr(self, "_rng_state", None)
        if state is not None:
            restore_buffer_rng_state(state, self.replay_buffer)

    @classmethod
    def from_pretrained(
        cls: type[SelfPersistent],
        path: str | pathlib.Path,
        env: GymEnv | None = None,
        warmup_steps: int | None = None,
        warmup_q_loss: bool | None = None,
        device: th.device | str = "auto",
        **kwargs: Any,
    ) -> SelfPersistent:
        """CFP-style fine-tuning from any saved model of the same algorithm family, an O2O checkpoint included.

        The actor (BC flow and, where the family has one, the one-step policy) and the actor's optimiser state come
        from the file; the critic, its target and its optimiser are created afresh. The result is a normal CFP
        model at the start of its warm-up (``phase == "warmup"``, no warm-up update done yet, no online step): call
        ``learn(n)`` to warm the new critic up on the offline data and fine-tune online. It saves, loads and resumes
        like any other model.

        :param path: a model saved by this family's O2O or CFP class (e.g. an ``FQL`` file for ``FQL_CFP``)
        :param env: the environment to fine-tune on
        :param warmup_steps: warm-up updates (default: this class's default, 10k)
        :param warmup_q_loss: keep the actor's Q-loss during the warm-up (default: True)
        :param device: torch device
        :param kwargs: attributes to change, e.g. ``dataset=...``, ``learning_rate=...``, ``seed=...``
        :raises CheckpointError: when the file is not of this family, or ``cls`` is not a CFP class
        """
        if cls.paradigm != "cfp":
            raise CheckpointError(f"{cls.__name__} keeps its offline critic; from_pretrained is for the *_CFP classes")
        saved = checkpoint_class_name(path)
        if checkpoint_family(path) != cls.family():
            raise CheckpointError(
                f"{os.fspath(path)!r} was saved by {saved}, of another algorithm family than {cls.__name__}; "
                f"from_pretrained needs the same networks (a {cls.family()} model)"
            )
        model = cls._load_unchecked(path, env, device, None, False, True, False, kwargs)
        offline_updates = model.offline_updates
        model.set_warmup(
            cls.default_warmup_steps if warmup_steps is None else warmup_steps,
            True if warmup_q_loss is None else warmup_q_loss,
        )
        model.policy.reset_critic()
        model._create_aliases()
        model.phase_state = PhaseState(Phase.WARMUP, offline_updates=offline_updates, critic_reset=True)
        model.num_timesteps, model._episode_num, model._last_obs = 0, 0, None
        model._rollout_queue, model._rollout_episode_start = None, None
        model.pretrained_from = saved
        return model

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return list(SAVED_TORCH_ATTRIBUTES), []
