"""What a run shows while it trains: SB3's progress display convention, for every phase.

- ``progress_bar=True`` draws the bar of SB3's ``ProgressBarCallback`` (``tqdm.rich``) in each phase: SB3's own
  callback in the online phase, :func:`phase_bar` (in updates) in the offline phase and the CFP warm-up;
- ``verbose >= 1`` prints one line as each phase starts (:func:`phase_banner`), and SB3's logger tables;
- while a bar is live, the logger's tables print above it, not into it (:func:`print_above_bars`).
"""

from __future__ import annotations

import io
import sys
import warnings
from typing import Any

from stable_baselines3.common.logger import HumanOutputFormat, Logger


def describe_phase(model: Any, phase: str, count: int) -> str:
    """The one-line banner of a phase of ``model`` that will run ``count`` updates (online: env steps).

    :param model: a flow algorithm (it has ``paradigm``)
    :param phase: ``offline``, ``warmup`` or ``online``
    :param count: updates (offline, warm-up) or env steps (online) that the phase runs now
    """
    what = {
        ("offline", "o2o"): f"{count} updates of the actor and the critic on the offline data",
        ("offline", "cfp"): f"{count} critic-free updates of the behaviour-cloning actor on the offline data",
        ("warmup", "cfp"): f"{count} updates of a fresh critic (and the actor) on the offline data",
        ("online", "o2o"): f"{count} environment steps, updates on offline and online data",
        ("online", "cfp"): f"{count} environment steps, updates on offline and online data",
    }.get((phase, model.paradigm))
    if what is None:
        raise ValueError(f"{type(model).__name__} ({model.paradigm}) has no {phase!r} phase")
    return f"{type(model).__name__} {phase} phase: {what}"


def phase_banner(model: Any, phase: str, count: int) -> None:
    """Print :func:`describe_phase` when ``model.verbose >= 1``.

    :param model: a flow algorithm
    :param phase: ``offline``, ``warmup`` or ``online``
    :param count: updates (offline, warm-up) or env steps (online) that the phase runs now
    """
    if model.verbose >= 1:
        print(describe_phase(model, phase, count), flush=True)


def phase_bar(model: Any, phase: str, total: int, show: bool | None) -> Any:
    """The progress bar of an offline or warm-up phase (in updates), the same kind as SB3's online one; or None.

    :param model: a flow algorithm
    :param phase: ``offline`` or ``warmup``
    :param total: updates the phase runs now
    :param show: draw the bar (None: when ``model.verbose >= 1``)
    """
    if total <= 0 or not (model.verbose >= 1 if show is None else show):
        return None
    from tqdm import TqdmExperimentalWarning
    from tqdm.rich import tqdm

    print_above_bars(model.logger)
    with warnings.catch_warnings():  # tqdm.rich says it is experimental; SB3 uses it all the same
        warnings.simplefilter("ignore", TqdmExperimentalWarning)
        return tqdm(total=total, desc=f"{type(model).__name__} {phase}", unit="upd")


class _CurrentStdout(io.TextIOBase):
    """Writes to whatever ``sys.stdout`` is when it writes (rich's proxy, which prints above a live bar)."""

    def write(self, text: str) -> int:
        return sys.stdout.write(text)

    def flush(self) -> None:
        sys.stdout.flush()


def print_above_bars(logger: Logger) -> None:
    """Make ``logger``'s stdout tables go through the current ``sys.stdout``, so that they print above a live bar.

    SB3's logger keeps the ``sys.stdout`` object of its creation, and a rich bar swaps ``sys.stdout`` for a proxy
    only while it is live: without this, the tables land inside the bar. Idempotent.

    :param logger: an SB3 logger
    """
    for output in logger.output_formats:
        if isinstance(output, HumanOutputFormat) and output.file in (sys.stdout, sys.__stdout__):
            output.file = _CurrentStdout()
