"""Optuna samplers of the eight variants for RL Zoo's ``-optimize`` (registered by :func:`sb3_cfp.zoo.register_zoo`).

Each sampler has RL Zoo's signature ``sampler(trial, n_actions, n_envs, additional_args) -> hyperparams`` and
samples the hyperparameters the paper tunes per task, plus the learning rate:

============================  ==========================================================================
variant                       sampled
============================  ==========================================================================
FQL, QCFQL, QCFQL-nstep       ``alpha`` (behaviour-regularisation weight), ``learning_rate``
QC                            ``num_samples`` (best-of-N), ``learning_rate``
every ``*_cfp`` variant       additionally ``warmup_steps``
============================  ==========================================================================

The grids hold the values of the paper's tables (the task-specific hyperparameters and the CFP warm-up steps) and
their neighbours. The trial parameters have the constructor's names, so the converter
(:func:`convert_flow_params`, used by ``--storage ... --study-name ... --trial-id``) only casts them.
Every other key (``offline_steps``, nets, ...) comes from the YAML entry; for affordable trials lower
``offline_steps`` / ``warmup_steps`` with ``-params`` and ``-n``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import optuna

from sb3_cfp import registry

ALPHA_CHOICES: tuple[int, ...] = (10, 30, 100, 300, 1000, 3000, 10000)
"""alpha grid (the paper uses 100, 300, 1000 and 10000)."""

NUM_SAMPLES_CHOICES: tuple[int, ...] = (4, 8, 16, 32, 64)
"""best-of-N grid (the paper uses 16, 32 and 64)."""

WARMUP_STEPS_CHOICES: tuple[int, ...] = (0, 5_000, 10_000, 30_000, 50_000, 100_000, 200_000)
"""Warm-up grid (the paper uses 5k, 10k, 30k, 50k, 100k and 200k; 0 is "no warm-up")."""

LEARNING_RATE_RANGE: tuple[float, float] = (1e-5, 1e-3)
"""Log-uniform learning-rate range around the paper's 3e-4."""

Sampler = Callable[[optuna.Trial, int, int, dict], dict[str, Any]]


def convert_flow_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """Turn trial parameters (:attr:`optuna.trial.FrozenTrial.params`) into constructor keyword arguments.

    :param sampled_params: parameters named as the constructor arguments
    """
    hyperparams: dict[str, Any] = {}
    for key, value in sampled_params.items():
        if key == "learning_rate":
            hyperparams[key] = float(value)
        elif key in ("num_samples", "warmup_steps"):
            hyperparams[key] = int(value)
        elif key == "alpha":
            hyperparams[key] = float(value)
        else:
            hyperparams[key] = value
    return hyperparams


def sample_flow_params(trial: optuna.Trial, algo: str) -> dict[str, Any]:
    """Sample the tuned hyperparameters of ``algo`` (see the module docstring).

    :param trial: the Optuna trial
    :param algo: an RL Zoo key of :data:`sb3_cfp.registry.KEYS`
    """
    variant = registry.entry(algo)
    params: dict[str, Any] = {}
    if variant.family == "qc":
        params["num_samples"] = trial.suggest_categorical("num_samples", list(NUM_SAMPLES_CHOICES))
    else:
        params["alpha"] = trial.suggest_categorical("alpha", list(ALPHA_CHOICES))
    if variant.paradigm == "cfp":
        params["warmup_steps"] = trial.suggest_categorical("warmup_steps", list(WARMUP_STEPS_CHOICES))
    low, high = LEARNING_RATE_RANGE
    params["learning_rate"] = trial.suggest_float("learning_rate", low, high, log=True)
    return convert_flow_params(params)


def make_sampler(algo: str) -> Sampler:
    """RL Zoo sampler of one variant (``HYPERPARAMS_SAMPLER[algo]``).

    :param algo: an RL Zoo key of :data:`sb3_cfp.registry.KEYS`
    """
    registry.entry(algo)  # validates the key

    def sampler(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
        return sample_flow_params(trial, algo)

    sampler.__name__ = f"sample_{algo}_params"
    sampler.__doc__ = f"Optuna sampler of {algo} (see :func:`sample_flow_params`)."
    return sampler


HYPERPARAMS_SAMPLER: dict[str, Sampler] = {algo: make_sampler(algo) for algo in registry.KEYS}
HYPERPARAMS_CONVERTER: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
    algo: convert_flow_params for algo in registry.KEYS
}
