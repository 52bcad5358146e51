"""Every algorithm's constructor lists SB3's arguments explicitly, in SB3's order, and takes SB3's forms of
``net_arch`` and ``replay_buffer_kwargs``."""

from __future__ import annotations

import inspect

import pytest
from helpers import PointEnv, make_dataset
from stable_baselines3 import SAC

from sb3_cfp import ALGORITHMS
from sb3_cfp.common.buffers import ChunkReplayBuffer

SB3_NAMES = [name for name in inspect.signature(SAC.__init__).parameters if name != "self"]
"""SAC's constructor arguments, in order: the reference order of an SB3 off-policy algorithm."""

SPECIFIC = {
    "fql": ["alpha", "normalize_q_loss"],
    "qc": ["num_samples"],
    "qcfql": ["alpha", "normalize_q_loss"],
    "qcfql_nstep": ["alpha", "bc_loss"],
}
OFFLINE_TO_ONLINE = [
    "dataset", "dataset_kwargs", "offline_steps", "warmup_steps", "warmup_q_loss", "horizon", "flow_steps", "q_agg",
    "offline_ratio", "phase_log_interval", "offline_shard_interval", "divergence_guard", "precision", "compile_update",
]  # fmt: skip


@pytest.mark.parametrize("key", sorted(ALGORITHMS))
def test_signature_lists_sb3_arguments_in_sb3_order(key: str) -> None:
    parameters = inspect.signature(ALGORITHMS[key]).parameters
    assert not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()), "no **kwargs"
    positional = [n for n, p in parameters.items() if p.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD]
    keyword_only = [n for n, p in parameters.items() if p.kind is inspect.Parameter.KEYWORD_ONLY]
    assert positional[:2] == ["policy", "env"]
    assert positional == [n for n in SB3_NAMES if n in positional]  # SB3's names, SB3's order
    assert {"learning_rate", "buffer_size", "batch_size", "tau", "gamma", "train_freq", "gradient_steps"} <= set(
        positional
    )
    assert {"replay_buffer_class", "replay_buffer_kwargs", "policy_kwargs", "seed", "device"} <= set(positional)
    assert keyword_only == OFFLINE_TO_ONLINE + SPECIFIC[key.removesuffix("_cfp")]
    assert parameters["learning_rate"].default == 3e-4 and parameters["batch_size"].default == 256


def test_net_arch_dict_and_replay_buffer_kwargs() -> None:
    model = ALGORITHMS["qcfql_cfp"](
        "MlpPolicy", PointEnv(), dataset=make_dataset(2), horizon=2, offline_steps=2, warmup_steps=2,
        policy_kwargs=dict(net_arch=dict(pi=[16, 8], qf=[32])), replay_buffer_kwargs=dict(check_continuity=False),
    )  # fmt: skip
    policy = model.policy
    assert policy.net_arch == [16, 8] and policy.critic_arch == [32]
    assert policy.actor_bc_flow.net[0].out_features == 16 and policy.critic.net.layers[0].out_features == 32
    assert isinstance(model.replay_buffer, ChunkReplayBuffer) and not model.replay_buffer.check_continuity
    model.learn(3)
    only_pi = ALGORITHMS["fql"](
        "MlpPolicy", PointEnv(), dataset=make_dataset(2), policy_kwargs=dict(net_arch=dict(pi=[8]))
    )
    assert only_pi.policy.critic_arch == [8]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(policy_kwargs=dict(net_arch=dict(pi=[8], vf=[8]))), "takes the keys 'pi'"),
        (dict(policy_kwargs=dict(net_arch=dict(qf=[8]), critic_arch=[4])), "either as net_arch=dict"),
        (dict(policy_kwargs=dict(net_arch=[])), "non-empty list"),
        (dict(policy_kwargs=dict(net_arch=[8, 0])), "width must be >= 1"),
        (dict(replay_buffer_kwargs=dict(horizon=3)), "not in replay_buffer_kwargs"),
        (dict(replay_buffer_class=object), "ChunkReplayBuffer"),
        (dict(optimize_memory_usage=True), "optimize_memory_usage=True is not supported"),
    ],
)
def test_sb3_arguments_fail_loudly(kwargs: dict, message: str) -> None:
    with pytest.raises((ValueError, TypeError), match=message):
        ALGORITHMS["fql"]("MlpPolicy", PointEnv(), dataset=make_dataset(2), **kwargs)
