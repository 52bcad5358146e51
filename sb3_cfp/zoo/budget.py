"""Step budgets: the one rule by which a shorter (or longer) run scales its phases, and the check that it learns.

A flow algorithm's budget has three parts: offline updates (``offline_steps``), CFP warm-up updates
(``warmup_steps``) and online env steps (``n_timesteps``), of which the first ``learning_starts`` make no update.
RL Zoo's ``-n`` and a grid's ``budget.steps`` scale all of them together with :func:`scale_phases`, so that a
smoke run of ``-n 200`` is the paper's run in miniature rather than 1M offline updates followed by 200 online steps
that never reach ``learning_starts``. :func:`check_online_updates` refuses a run whose online phase would make no
update at all.
"""

from __future__ import annotations

import inspect
from collections.abc import Collection, Mapping
from typing import Any

PHASE_STEP_KEYS: tuple[str, ...] = ("offline_steps", "warmup_steps", "learning_starts", "phase_log_interval")
"""Entry keys that scale with the online budget: the other phases' lengths and the logging interval."""

STEP_KEYS: tuple[str, ...] = ("offline_steps", "warmup_steps", "n_timesteps", "learning_starts", "phase_log_interval")
"""Every step count of an RL Zoo entry: what a grid's ``budget.steps`` multiplies."""


class BudgetError(ValueError):
    """A budget that would make a run silently useless, with a message naming the settings to change."""


def scale_count(value: int, factor: float) -> int:
    """``value * factor``, rounded, at least 1 unless ``value`` is 0 (a phase that is off stays off).

    :param value: a step count
    :param factor: the scale factor (> 0)
    """
    if value == 0:
        return 0
    return max(1, int(round(value * factor)))


def scale_phases(entry: Mapping[str, Any], n_timesteps: int, keep: Collection[str] = ()) -> dict[str, Any]:
    """An RL Zoo entry with ``n_timesteps`` online steps and every other phase scaled by the same factor.

    The factor is ``n_timesteps / entry["n_timesteps"]``; the keys of :data:`PHASE_STEP_KEYS` are scaled with
    :func:`scale_count`, except those in ``keep`` (values the user set explicitly, e.g. with ``-params``).

    :param entry: the entry (``n_timesteps`` and the step counts it holds)
    :param n_timesteps: the new online budget (> 0)
    :param keep: keys to leave as they are
    :raises BudgetError: when the entry has no positive ``n_timesteps`` to scale from
    """
    configured = entry.get("n_timesteps")
    if isinstance(configured, bool) or not isinstance(configured, (int, float)) or configured <= 0:
        raise BudgetError(
            f"cannot scale the phases to {n_timesteps} online steps: the entry's n_timesteps is {configured!r}, "
            "not a positive number"
        )
    factor = n_timesteps / configured
    scaled = dict(entry)
    scaled["n_timesteps"] = int(n_timesteps)
    for key in PHASE_STEP_KEYS:
        if key in scaled and scaled[key] is not None and key not in keep:
            scaled[key] = scale_count(int(scaled[key]), factor)
    return scaled


def default_learning_starts(cls: type) -> int:
    """The ``learning_starts`` default of an algorithm class's constructor.

    :param cls: an SB3 off-policy algorithm class
    """
    return int(inspect.signature(cls).parameters["learning_starts"].default)


def check_online_updates(n_timesteps: int, learning_starts: int, where: str) -> None:
    """Refuse an online phase that ends before its first update (SB3 updates once ``num_timesteps >
    learning_starts``).

    :param n_timesteps: online env steps
    :param learning_starts: online env steps before the first update
    :param where: what the run is, for the message (e.g. ``"fql_cfp on cube-double-play-singletask-task2-v0"``)
    :raises BudgetError: when ``n_timesteps <= learning_starts``
    """
    if n_timesteps <= learning_starts:
        raise BudgetError(
            f"{where}: {n_timesteps} online steps with learning_starts {learning_starts} make no online update; "
            f"give more online steps or a smaller learning_starts (at most {max(n_timesteps - 1, 0)})"
        )
