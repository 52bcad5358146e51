"""Parameter fingerprints of seeded tiny runs of all 8 classes, phase by phase (a refactoring must keep them).

python tests/fingerprint.py [--out FILE.json]

For every algorithm the same tiny run is made three ways -- the phase methods one by one, one ``learn()`` call, and
the phase methods in slices with a save/load in between -- and the SHA-256 of all parameters (and of both
optimisers' states) is recorded after the offline phase, after the warm-up (CFP) and after the online steps. A change
that claims to keep the numerics leaves this file's output byte-identical on the same machine and torch build;
``tests/test_fingerprints.py`` compares it with the committed record made on a machine of the same kind
(``tests/fingerprints.json`` is a list of such outputs, one per kind of machine: make a new kind's record from the
code as it was before the change being checked, and add it to the list).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import platform
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import PointEnv, make_dataset, make_model  # noqa: E402

from sb3_cfp import ALGORITHMS  # noqa: E402

OFFLINE, WARMUP, ONLINE = 6, 4, 40
ROUTES = ("methods", "learn", "sliced")


def digest(model: Any) -> str:
    """SHA-256 over every parameter and buffer of the policy and both optimisers' state tensors, in order."""
    h = hashlib.sha256()
    for name, tensor in model.policy.state_dict().items():
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    for optimizer in (model.policy.actor_optimizer, model.policy.critic_optimizer):
        for state in optimizer.state_dict()["state"].values():
            for key in sorted(state):
                value = state[key]
                h.update(value.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def build(key: str) -> Any:
    return make_model(key, offline_steps=OFFLINE, warmup_steps=WARMUP, learning_starts=5, train_freq=2)


def run(key: str, route: str) -> dict[str, str]:
    """The fingerprints after each phase of ``key``'s tiny run, made along ``route``."""
    torch.manual_seed(0)
    np.random.seed(0)
    model = build(key)
    cfp = model.paradigm == "cfp"
    out: dict[str, str] = {}
    if route == "learn":
        model.learn(ONLINE)
        out["online"] = digest(model)
        return out
    model = run_phase(model, "pretrain", OFFLINE, route)
    out["offline"] = digest(model)
    if cfp:
        model = run_phase(model, "reset_critic_and_warmup", WARMUP, route)
        out["warmup"] = digest(model)
    model.learn(ONLINE)
    out["online"] = digest(model)
    return out


def run_phase(model: Any, method: str, length: int, route: str) -> Any:
    """Run a pre-online phase with ``model.<method>()``: at once, or (``sliced``) half, save/load, the rest."""
    if route == "sliced":
        getattr(model, method)(steps=length // 2)
        model = reload(model)
    getattr(model, method)()
    return model


def reload(model: Any) -> Any:
    """Save to memory and load back (the dataset is passed again, as a user resuming a run does)."""
    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    return type(model).load(buffer, env=PointEnv(), dataset=make_dataset(4))


def machine() -> dict[str, str]:
    """What the fingerprints depend on besides the code: torch build and the CPU's vector extensions."""
    flags = ""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        found = set(re.findall(r"\b(avx512f|avx512_bf16|amx_bf16|avx2)\b", cpuinfo.read_text()))
        flags = " ".join(sorted(found))
    return {"torch": torch.__version__, "numpy": np.__version__, "machine": platform.machine(), "cpu_flags": flags}


def fingerprints() -> dict[str, Any]:
    torch.set_num_threads(1)
    return {
        "machine": machine(),
        "runs": {key: {route: run(key, route) for route in ROUTES} for key in sorted(ALGORITHMS)},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the JSON here (default: standard output)")
    args = parser.parse_args()
    text = json.dumps(fingerprints(), indent=1, sort_keys=True) + "\n"
    if args.out:
        args.out.write_text(text)
    else:
        sys.stdout.write(text)


if __name__ == "__main__":
    main()
