"""RL Zoo registration, Optuna samplers, CLI defaults, replay-buffer resumption and the in-process phase checkpoints."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import optuna
import pytest
from helpers import CONFIG_DIR, PointEnv, make_dataset, read_zoo_yaml, zoo_policy_kwargs

from sb3_cfp import ALGORITHMS

# ----------------------------------------------------------------------------------------------------------------
# Registration, samplers, CLI defaults
# ----------------------------------------------------------------------------------------------------------------


def test_register_zoo() -> None:
    import rl_zoo3
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

    from sb3_cfp.registry import KEYS as ALGORITHM_KEYS
    from sb3_cfp.zoo import register_zoo

    assert sorted(ALGORITHM_KEYS) == sorted(ALGORITHMS)
    register_zoo()
    register_zoo()  # idempotent
    for key, cls in ALGORITHMS.items():
        assert rl_zoo3.ALGOS[key] is cls
        assert key in HYPERPARAMS_SAMPLER and key in HYPERPARAMS_CONVERTER
    assert "sac" in rl_zoo3.ALGOS


@pytest.mark.parametrize("algo", sorted(ALGORITHMS))
def test_sampler(algo: str) -> None:
    from sb3_cfp.zoo.hyperparams_opt import (
        ALPHA_CHOICES,
        HYPERPARAMS_CONVERTER,
        HYPERPARAMS_SAMPLER,
        NUM_SAMPLES_CHOICES,
        WARMUP_STEPS_CHOICES,
    )

    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    trial = study.ask()
    params = HYPERPARAMS_SAMPLER[algo](trial, 5, 1, {})
    base = algo.removesuffix("_cfp")
    expected_keys = {"learning_rate", "num_samples" if base == "qc" else "alpha"}
    if algo.endswith("_cfp"):
        expected_keys.add("warmup_steps")
        assert params["warmup_steps"] in WARMUP_STEPS_CHOICES
    assert set(params) == expected_keys
    assert 1e-5 <= params["learning_rate"] <= 1e-3
    if base == "qc":
        assert params["num_samples"] in NUM_SAMPLES_CHOICES
    else:
        assert params["alpha"] in ALPHA_CHOICES
    assert HYPERPARAMS_CONVERTER[algo](trial.params) == params
    # the sampled values are valid constructor arguments
    kwargs = {k: v for k, v in read_zoo_yaml(algo)["default"].items() if k not in ("n_timesteps", "env_kwargs")}
    kwargs["policy_kwargs"] = zoo_policy_kwargs(kwargs["policy_kwargs"])
    model = ALGORITHMS[algo](env=PointEnv(), dataset=make_dataset(2), **{**kwargs, **params})
    assert model.learning_rate == params["learning_rate"]


def test_cli_defaults() -> None:
    from sb3_cfp.train import with_flow_defaults

    args = with_flow_defaults(["--algo", "fql_cfp", "--env", "x", "--eval-freq", "7"])
    assert args[:4] == ["--eval-freq", "100000", "--eval-episodes", "50"]
    assert args[args.index("--conf-file") + 1] == str(CONFIG_DIR / "fql_cfp.yml")
    assert args[-2:] == ["--eval-freq", "7"]  # argparse keeps the last value: the user's
    assert with_flow_defaults(["--algo", "sac"]) == ["--algo", "sac"]
    assert with_flow_defaults(["--algo=qc"])[-1] == "--algo=qc"


def test_replay_buffer_path(tmp_path: Path) -> None:
    from sb3_cfp.zoo.exp_manager import replay_buffer_path

    (tmp_path / "rl_model_replay_buffer_300_steps.pkl").touch()
    assert replay_buffer_path(str(tmp_path / "rl_model_300_steps.zip")) == str(
        tmp_path / "rl_model_replay_buffer_300_steps.pkl"
    )
    assert replay_buffer_path(str(tmp_path / "rl_model_400_steps.zip")) is None
    assert replay_buffer_path(str(tmp_path / "env.zip")) is None
    (tmp_path / "replay_buffer.pkl").touch()
    assert replay_buffer_path(str(tmp_path / "env.zip")) == str(tmp_path / "replay_buffer.pkl")
    assert replay_buffer_path(str(tmp_path / "rl_model_offline_20_updates.zip")) is None


# ----------------------------------------------------------------------------------------------------------------
# Phase checkpoints (in process)
# ----------------------------------------------------------------------------------------------------------------


def test_zoo_phases_checkpoint_and_resume(tmp_path: Path) -> None:
    from sb3_cfp.zoo.callbacks import ZooPhases

    def make(**kwargs: Any):
        return ALGORITHMS["fql_cfp"](
            "MlpPolicy",
            env=PointEnv(),
            dataset=make_dataset(2),
            offline_steps=7,
            warmup_steps=5,
            batch_size=8,
            policy_kwargs=dict(net_arch=[8]),
            seed=0,
            **kwargs,
        )

    model = make()
    phases = ZooPhases(save_freq=3, save_path=str(tmp_path))
    model.learn(4, callback=[phases])
    names = [str(Path(p).relative_to(tmp_path)) for p in phases.saved]
    assert names == [
        "checkpoints/0-offline-000000000003/model.zip",
        "checkpoints/0-offline-000000000006/model.zip",
        "checkpoints/0-offline-000000000007/model.zip",  # the end of the phase
        "checkpoints/1-warmup-000000000003/model.zip",
        "checkpoints/1-warmup-000000000005/model.zip",
    ]
    assert model.offline_updates == 7 and model.warmup_updates == 5 and model._n_updates == 7 + 5 + 4

    first = tmp_path / names[0]
    resumed = type(model).load(first, env=PointEnv(), dataset=make_dataset(2))
    assert resumed.phase == "offline" and resumed.offline_updates == 3 and not resumed.critic_reset_done
    again = ZooPhases(save_freq=3, save_path=str(tmp_path / "again"))
    resumed.learn(2, callback=[again])
    assert [str(Path(p).relative_to(tmp_path / "again")) for p in again.saved][:2] == names[1:3]
    assert resumed.offline_updates == 7 and resumed.warmup_updates == 5 and resumed._n_updates == 3 + 4 + 5 + 2

    warm = type(model).load(tmp_path / names[3], env=PointEnv(), dataset=make_dataset(2))
    assert warm.phase == "warmup" and warm.critic_reset_done
    warm.learn(1, callback=[ZooPhases()])
    assert warm.offline_updates == 7 and warm.warmup_updates == 5 and warm._n_updates == 7 + 5 + 1


def test_zoo_phases_warmup_override() -> None:
    from sb3_cfp.zoo.callbacks import ZooPhases

    model = ALGORITHMS["qcfql_cfp"](
        "MlpPolicy",
        env=PointEnv(),
        dataset=make_dataset(2),
        offline_steps=2,
        warmup_steps=50,
        batch_size=8,
        horizon=2,
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
    )
    model.learn(2, callback=[ZooPhases(warmup_steps=3, q_loss=False)])
    assert model.warmup_updates == 3 and model.warmup_q_loss is False
