"""How deep one CFP warm-up update runs through the package: from ``learn()`` to each loss function, the chain of
calls passes through at most five of the package's files (docs/architecture.md gives the path)."""

from __future__ import annotations

import sys
from pathlib import Path
from types import FrameType
from typing import Any

from helpers import make_model

import sb3_cfp
from sb3_cfp.common import flow, objective
from sb3_cfp.fql.fql import FQL

ROOT = Path(sb3_cfp.__file__).parent
LOSSES = {
    FQL._actor_loss.__code__: "FQL._actor_loss",
    flow.flow_matching_loss.__code__: "flow_matching_loss",
    objective.q_term.__code__: "q_term",
    objective.td_loss.__code__: "td_loss",
}


def warmup_call_chains() -> dict[str, list[tuple[str, str]]]:
    """For each loss function, the package's frames (file, function) on the stack when a warm-up update calls it."""
    model = make_model("fql_cfp", offline_steps=1, warmup_steps=1, learning_starts=10)
    chains: dict[str, list[tuple[str, str]]] = {}

    def profile(frame: FrameType, event: str, arg: Any) -> None:
        if event != "call" or frame.f_code not in LOSSES or str(model.phase) != "warmup":
            return
        chain, current = [], frame
        while current is not None:
            path = Path(current.f_code.co_filename)
            if ROOT in path.parents:
                chain.append((path.relative_to(ROOT).as_posix(), current.f_code.co_name))
            current = current.f_back
        chains.setdefault(LOSSES[frame.f_code], chain[::-1])

    sys.setprofile(profile)
    try:
        model.learn(2)
    finally:
        sys.setprofile(None)
    return chains


def test_a_warmup_update_reaches_each_loss_through_at_most_five_files() -> None:
    chains = warmup_call_chains()
    assert sorted(chains) == sorted(LOSSES.values())
    for loss, chain in chains.items():
        files = {name for name, _ in chain}
        assert chain[0] == ("common/base.py", "learn"), chain
        assert len(files) <= 5, (loss, chain)
        assert ("common/phases.py", "run") in chain, chain  # the one phase driver
