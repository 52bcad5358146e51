"""A tiny run with checkpoints every few updates, resumable from its newest checkpoint (run by the tests).

python tests/resume_script.py --algo fql_cfp --dir DIR [--resume] [--sleep 0.01]
Writes DIR/final.zip when training is complete.
"""

from __future__ import annotations

import argparse
import time

import torch
from helpers import PointEnv, make_dataset

import sb3_cfp
from sb3_cfp.common.callbacks import Checkpoint, PhaseCallback
from sb3_cfp.common.checkpoint_folder import latest_checkpoint

OFFLINE, WARMUP, ONLINE = 60, 40, 12


class SlowDown(PhaseCallback):
    """Sleep after every update and env step, so that a test can kill the process inside a phase."""

    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.seconds = seconds

    def _on_update(self) -> bool:
        time.sleep(self.seconds)
        return True

    def _on_step(self) -> bool:
        time.sleep(self.seconds)
        return True


def build(algo: str) -> object:
    kwargs = dict(
        dataset=make_dataset(4), offline_steps=OFFLINE, batch_size=16, seed=0, phase_log_interval=10,
        learning_starts=2, policy_kwargs=dict(net_arch=[16, 16]),
    )  # fmt: skip
    if algo.endswith("_cfp"):
        kwargs["warmup_steps"] = WARMUP
    if algo not in ("fql", "fql_cfp"):
        kwargs["horizon"] = 3
    if algo.startswith("qc_") or algo == "qc":
        kwargs["num_samples"] = 4
    return sb3_cfp.ALGORITHMS[algo]("MlpPolicy", PointEnv(), **kwargs)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--algo", required=True)
    parser.add_argument("--dir", required=True)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--sleep", type=float, default=0.0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.resume and latest_checkpoint(args.dir) is not None:
        model = sb3_cfp.load_checkpoint(args.dir, env=PointEnv(), dataset=make_dataset(4))
        reset = False
    else:
        model, reset = build(args.algo), True
    callbacks = [Checkpoint(args.dir, every=5, online_every=3, keep_last=3, save_replay_buffer=True)]
    if args.sleep > 0:
        callbacks.append(SlowDown(args.sleep))
    model.learn(ONLINE - model.num_timesteps, callback=callbacks, reset_num_timesteps=reset)
    model.save(f"{args.dir}/final.zip")


if __name__ == "__main__":
    main()
