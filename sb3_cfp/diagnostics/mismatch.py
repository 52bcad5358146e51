"""Critic-mismatch diagnostic of an SB3 flow model: roll its policy out, compare its critic with the returns.

:func:`critic_mismatch` rolls the policy out with the evaluation protocol (:mod:`sb3_cfp.common.evaluation`:
open-loop chunks, sampled noise, episode ``i`` seeded ``seed + i``), records the executed (scaled) actions, and
measures the critic, its target and, optionally, a *reference* critic on the visited
(state, chunk) pairs with :mod:`sb3_cfp.diagnostics.core`. The reference is what CFP would start online with: a
fresh critic trained for ``reference_steps`` TD updates on the offline data, for the same (frozen) actor.

The model's own state is not changed (the reference works on a deep copy of the policy), and the global random
streams are restored afterwards (:func:`~sb3_cfp.common.checkpoints.isolated_rng`); ``seed`` makes the rollouts
and resamples reproducible.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_cfp.common.checkpoints import isolated_rng
from sb3_cfp.common.evaluation import evaluation_envs, run_episodes
from sb3_cfp.common.networks import aggregate_q, polyak_update_
from sb3_cfp.common.objective import td_loss
from sb3_cfp.diagnostics.core import (
    Episode,
    MetricTable,
    PairBatch,
    Recommendation,
    RecommendationRule,
    bias_by_time,
    bootstrap_metrics,
    build_pairs,
    infer_time_limit,
    min_remaining_steps,
    recommend,
)

CRITIC = "critic"
TARGET = "critic_target"
REFERENCE = "reference"


# ---------------------------------------------------------------------------- checks
def check_has_critic(model: Any) -> None:
    """Raise unless ``model`` is a flow model whose critic has been trained (or warmed up) at all.

    :param model: the model
    :raises TypeError: not a flow model with a critic ensemble
    :raises ValueError: a CFP model before its warm-up, or an O2O model before any offline update
    """
    policy = getattr(model, "policy", None)
    if policy is None or not hasattr(policy, "critic") or not hasattr(policy, "sample_chunks"):
        raise TypeError(f"critic_mismatch needs an sb3_cfp flow model with a critic, got {type(model).__name__}")
    name = type(model).__name__
    if getattr(model, "paradigm", None) == "cfp" and not getattr(model, "critic_reset_done", False):
        raise ValueError(
            f"{name} (CFP) has no critic yet: its offline phase trains the actor only and the critic is created by "
            "the warm-up; run model.reset_critic_and_warmup() (or learn()) first"
        )
    if getattr(model, "phase", None) == "offline" and getattr(model, "offline_updates", 1) == 0:
        raise ValueError(f"{name} has an untrained critic (no offline update yet); run model.pretrain() first")


def check_spaces(model: Any, env: VecEnv) -> None:
    """Raise ``ValueError`` naming the mismatch if the env's spaces differ from the model's.

    :param model: the model
    :param env: the (vectorised) env
    """
    for what, ours, theirs in (
        ("observation", model.observation_space, env.observation_space),
        ("action", model.action_space, env.action_space),
    ):
        if ours != theirs:
            raise ValueError(
                f"the env's {what} space {theirs} does not match the model's {ours}: "
                "the diagnostic must run in the env the model acts in"
            )


def as_vec_env(env: gym.Env | VecEnv | str) -> VecEnv:
    """A VecEnv view of an env, an env id or a VecEnv.

    :param env: the env
    :return: the VecEnv
    """
    if isinstance(env, str):
        import sb3_cfp  # noqa: F401  (registers the project's ids)

        try:
            env = gym.make(env)
        except gym.error.Error as err:
            raise ValueError(f"cannot make env {env!r}: {err}") from err
    if isinstance(env, VecEnv):
        return env
    if isinstance(env, gym.Env):
        return DummyVecEnv([lambda: env])
    raise TypeError(f"env must be a gymnasium Env, a VecEnv or an env id, got {type(env).__name__}")


def env_time_limit(env: VecEnv) -> int | None:
    """The time limit of the env's spec (``max_episode_steps``), if it declares one.

    :param env: the VecEnv
    :return: the limit or None
    """
    try:
        specs = env.get_attr("spec")
    except AttributeError:
        return None
    limits = [getattr(s, "max_episode_steps", None) for s in specs]
    limits = [int(x) for x in limits if x is not None]
    return max(limits) if limits else None


# ---------------------------------------------------------------------------- rollouts and critics
def rollout(model: Any, env: VecEnv, n_episodes: int, seed: int | None = None) -> list[Episode]:
    """Act with the model's policy and record ``n_episodes`` episodes, with the evaluation protocol
    (:func:`~sb3_cfp.common.evaluation.run_episodes`): episode ``i`` starts from the env reset with seed
    ``seed + i`` and draws its noise (sampled, as in training) from a generator seeded the same way.

    :param model: the model
    :param env: a ``DummyVecEnv`` of copies of one env (that many episodes run side by side)
    :param n_episodes: number of episodes
    :param seed: seed of episode 0 (None: a fresh one from the operating system's entropy)
    :return: the episodes, episode ``i`` at index ``i``
    """
    if seed is None:
        seed = int(np.random.SeedSequence().generate_state(1)[0] >> 1)
    ran = run_episodes(model.policy, evaluation_envs(env), n_episodes, seed, record_steps=True)
    return [
        Episode(
            observations=np.stack(episode.observations),  # type: ignore[arg-type]
            actions=np.stack(episode.actions),  # type: ignore[arg-type]
            rewards=np.asarray(episode.rewards, dtype=np.float64),
            terminated=not episode.truncated,
            truncated=episode.truncated,
            success=episode.success,
        )
        for episode in ran
    ]


def success_rate(episodes: list[Episode]) -> float | None:
    """Fraction of successful episodes; None when the env reports no success flag.

    :param episodes: the episodes
    """
    flags = [e.success for e in episodes]
    if not flags or any(flag is None for flag in flags):
        return None
    return float(np.mean(flags))


@th.no_grad()
def ensemble_values(critic: th.nn.Module, pairs: PairBatch, device: Any, batch: int = 4096) -> np.ndarray:
    """Every ensemble member's Q on the pairs.

    :param critic: a critic ensemble ``critic(obs, flat_chunks) -> (E, B)``
    :param pairs: the pairs
    :param device: torch device of the critic
    :param batch: pairs per forward pass
    :return: (E, N) float64 values
    """
    parts = []
    for start in range(0, len(pairs), batch):
        obs = th.as_tensor(pairs.observations[start : start + batch], dtype=th.float32, device=device)
        act = th.as_tensor(pairs.chunks[start : start + batch], dtype=th.float32, device=device)
        parts.append(critic(obs, act).double().cpu().numpy())
    return np.concatenate(parts, axis=1)


def _td_step(policy: Any, batch: Any, discount: float, q_agg: str, tau: float) -> float:
    """One critic-only TD update with the model's own TD loss and update order (actor untouched)."""
    loss, _ = td_loss(policy, batch, discount, q_agg)
    policy.critic_optimizer.zero_grad(set_to_none=True)
    loss.backward()
    # the target moves toward the pre-update critic, as in the model's update
    polyak_update_(list(policy.critic.parameters()), list(policy.critic_target.parameters()), tau)
    policy.critic_optimizer.step()
    return float(loss.detach())


def _require_offline_data(model: Any) -> None:
    """Load the model's offline data for the reference critic, or say why it cannot be had."""
    try:
        model.ensure_offline_data()
    except (ValueError, OSError, RuntimeError) as err:
        raise ValueError(f"the reference critic needs the model's offline data: {err}") from err


def reference_policy(model: Any, steps: int, batch_size: int | None = None) -> Any:
    """A copy of the model's policy with a fresh critic trained for ``steps`` TD updates on the offline data.

    It is the critic a CFP warm-up would start online with for this actor, except that the actor stays frozen
    (a CFP warm-up also updates it), so that the reference values the policy that was rolled out.

    :param model: the model (needs offline data: ``model.ensure_offline_data()`` loads it)
    :param steps: TD updates
    :param batch_size: minibatch size (default: the model's)
    :return: the new policy (the model is not modified, besides loading offline data into its buffer)
    """
    if steps < 1:
        raise ValueError(f"reference_steps must be >= 1, got {steps}")
    _require_offline_data(model)
    policy = copy.deepcopy(model.policy)
    policy.reset_critic()
    policy.set_training_mode(True)
    batch_size = int(batch_size or model.batch_size)
    buffer = model.replay_buffer
    # Draw the batches from the global numpy generator (seeded by the caller), not from the run's own sampler,
    # whose state is left as it was.
    run_sampler, buffer.rng = buffer.rng, np.random.default_rng(np.random.randint(2**31 - 1))
    try:
        for _ in range(steps):
            batch = buffer.sample(batch_size, source="offline")
            _td_step(policy, batch, model.gamma**model.horizon, model.q_agg, model.tau)
    finally:
        buffer.rng = run_sampler
    policy.set_training_mode(False)
    return policy


# ---------------------------------------------------------------------------- result
@dataclasses.dataclass
class CriticMismatchResult:
    """What :func:`critic_mismatch` measured.

    :param settings: algorithm, phase, gamma, horizon, ``q_agg``, episodes, seed, truncation rule, bootstrap
    :param table: metrics on the usable pairs (truncation rule applied); critics ``critic``, ``critic_target``,
        ``critic[i]`` (members), optionally ``reference``; gaps ``critic - reference``, ``critic_target -
        reference``
    :param all_pairs: the same for the critic and its target on every complete chunk, *without* the truncation
        rule (biased near time-limit ends; reported for comparison)
    :param recommendation: the rule's verdict on ``critic``
    :param episodes: episode statistics (number, lengths, mean undiscounted return, terminated/truncated fractions)
    :param bias_over_time: mean ``Q - G`` of the critic over bins of the chunk start step
    :param pairs: per-pair arrays (``returns``, ``time``, ``episode`` and each critic's values) for plots; not
        in :meth:`to_dict` unless asked
    """

    settings: dict[str, Any]
    table: MetricTable
    all_pairs: MetricTable | None
    recommendation: Recommendation
    episodes: dict[str, Any]
    bias_over_time: dict[str, list[float]]
    pairs: dict[str, np.ndarray]

    def to_dict(self, include_pairs: bool = False) -> dict[str, Any]:
        """JSON-ready view.

        :param include_pairs: include the per-pair arrays
        """
        out: dict[str, Any] = {
            "settings": self.settings,
            "episodes": self.episodes,
            "metrics": self.table.to_dict(),
            "metrics_all_pairs": None if self.all_pairs is None else self.all_pairs.to_dict(),
            "recommendation": self.recommendation.to_dict(),
            "bias_over_time": self.bias_over_time,
        }
        if include_pairs:
            out["pairs"] = {k: np.asarray(v).tolist() for k, v in self.pairs.items()}
        return out

    def save_json(self, path: str | Path, include_pairs: bool = False) -> Path:
        """Write :meth:`to_dict` as JSON (NaN as null).

        :param path: output file
        :param include_pairs: include the per-pair arrays
        :return: the path
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(include_pairs), indent=1, allow_nan=False) + "\n")
        return path

    def summary(self) -> str:
        """A text table of the metrics with their CIs, and the verdict."""
        s = self.settings
        rate = self.episodes.get("success_rate")
        success = "" if rate is None else f", success {100 * rate:.0f}%"
        lines = [
            f"critic mismatch of {s['algorithm']} (phase {s['phase']}, {s['paradigm']}) on {s['env']}: "
            f"{self.table.n_episodes} episodes, {self.table.n_pairs} pairs "
            f"(h={s['horizon']}, gamma={s['gamma']}, q_agg={s['q_agg']}, min_remaining={s['min_remaining']})",
            f"returns: std {self.table.return_std:.4g}; episodes: mean length {self.episodes['mean_length']:.1f}, "
            f"mean return {self.episodes['return_mean']:.4g}, terminated {100 * self.episodes['terminated']:.0f}%"
            f"{success}",
            f"{int(100 * s['confidence'])}% CIs from {s['n_bootstrap']} episode resamples",
            "",
            f"{'critic':<16}{'bias (Q - G)':>30}{'RMSE to G':>30}{'Spearman':>30}",
        ]

        def cell(e: Any) -> str:
            ci = "" if not math.isfinite(e.low) else f" [{e.low:.3g}, {e.high:.3g}]"
            return f"{e.value:.4g}{ci}"

        for name, row in self.table.estimates.items():
            lines.append(f"{name:<16}{cell(row['bias']):>30}{cell(row['rmse']):>30}{cell(row['spearman']):>30}")
        for name, row in self.table.gaps.items():
            lines.append(
                f"gap {name}: bias {cell(row['bias'])}, MSE {cell(row['mse'])}, Spearman {cell(row['spearman'])}"
            )
        if self.all_pairs is not None:
            row = self.all_pairs.estimates[CRITIC]
            lines.append(
                f"without the truncation rule ({self.all_pairs.n_pairs} pairs): critic bias {cell(row['bias'])}, "
                f"RMSE {cell(row['rmse'])}"
            )
        rec = self.recommendation
        lines += ["", f"verdict ({rec.basis}): {rec.verdict}", *(f"  - {r}" for r in rec.reasons)]
        return "\n".join(lines)

    def plot(self, path: str | Path) -> Path:
        """Save the PNG (Q vs return scatter; bias over the episode's steps). See :mod:`sb3_cfp.diagnostics.plots`.

        :param path: output file
        :return: the path
        """
        from sb3_cfp.diagnostics.plots import plot_result

        return plot_result(self, Path(path))


# ---------------------------------------------------------------------------- entry point
def critic_mismatch(
    model: Any,
    env: gym.Env | VecEnv | str,
    n_episodes: int = 20,
    seed: int | None = 0,
    tail_tol: float = 0.05,
    min_remaining: int | None = None,
    time_limit: int | None = None,
    reference_steps: int = 0,
    reference_batch_size: int | None = None,
    n_bootstrap: int = 1000,
    confidence: float = 0.95,
    rule: RecommendationRule | None = None,
) -> CriticMismatchResult:
    """Measure from online episodes how far the model's critic is from the returns of the policy that acts.

    :param model: an sb3_cfp flow model with a trained critic (an O2O model after ``pretrain()``, a CFP model
        after its warm-up, any model online)
    :param env: the env it acts in (an Env, a ``DummyVecEnv`` of copies of one env, or an env id); its spaces must
        equal the model's. Use a separate instance, not the model's training env: the rollouts reset it
    :param n_episodes: episodes to roll out (>= 1; the recommendation needs ``rule.min_episodes``)
    :param seed: seeds the env, the policy noise and the bootstrap (None: unseeded)
    :param tail_tol: truncation rule: use a pair only if the missing tail of its return weighs at most this,
        i.e. ``gamma^(steps to the truncation) <= tail_tol``
    :param min_remaining: the same rule in steps (overrides ``tail_tol``); 0 uses every complete chunk
    :param time_limit: the env's time limit (default: the spec's ``max_episode_steps``, else the longest
        truncated episode)
    :param reference_steps: if > 0, also measure a fresh critic trained for this many TD updates on the
        offline data (:func:`reference_policy`), and let the rule compare the two
    :param reference_batch_size: minibatch size of those updates (default: the model's)
    :param n_bootstrap: episode resamples of the CIs
    :param confidence: CI level
    :param rule: recommendation thresholds
    :return: the result
    """
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) or n_episodes < 1:
        raise ValueError(f"n_episodes must be an integer >= 1, got {n_episodes!r}")
    if min_remaining is not None and (not isinstance(min_remaining, (int, np.integer)) or min_remaining < 0):
        raise ValueError(f"min_remaining must be an integer >= 0, got {min_remaining!r}")
    check_has_critic(model)
    if reference_steps:  # before the rollouts: missing data is an error in seconds, not after them
        _require_offline_data(model)
    vec_env = as_vec_env(env)
    check_spaces(model, vec_env)
    gamma, horizon, q_agg = float(model.gamma), int(model.horizon), str(model.q_agg)
    min_rem = int(min_remaining) if min_remaining is not None else min_remaining_steps(gamma, tail_tol)
    limit = time_limit if time_limit is not None else env_time_limit(vec_env)
    with isolated_rng(seed):
        try:
            episodes = rollout(model, vec_env, int(n_episodes), seed)
        finally:
            if isinstance(env, str):  # we made it
                vec_env.close()
        reference = reference_policy(model, reference_steps, reference_batch_size) if reference_steps else None
        pairs = build_pairs(episodes, horizon, gamma, min_rem, limit)
        if len(pairs) == 0:
            longest = max(e.info.length for e in episodes)
            inferred = infer_time_limit([e.info for e in episodes], limit)
            raise ValueError(
                f"no usable pairs: every chunk start lies within min_remaining={min_rem} steps of a truncation "
                f"(time limit {inferred:g}, longest episode {longest}, gamma {gamma}); the env's time limit is short "
                "for this discount. Pass a larger tail_tol or a smaller min_remaining (0 uses every complete chunk; "
                "the returns near the end are then biased)"
            )
        values, table_values = _critic_values(model, reference, pairs)
        gaps = [(CRITIC, REFERENCE), (TARGET, REFERENCE)] if reference is not None else []
        bootstrap_rng = np.random.default_rng(None if seed is None else seed + 1)
        table = bootstrap_metrics(
            table_values,
            pairs.returns,
            pairs.episode,
            gaps=gaps,
            n_bootstrap=n_bootstrap,
            confidence=confidence,
            rng=bootstrap_rng,
            spearman_for=[n for n in (CRITIC, TARGET, REFERENCE) if n in table_values],
        )
        all_pairs = None
        if min_rem > 0:
            unfiltered = build_pairs(episodes, horizon, gamma, 0, limit)
            all_values, _ = _critic_values(model, None, unfiltered)
            all_pairs = bootstrap_metrics(
                {CRITIC: all_values[CRITIC], TARGET: all_values[TARGET]},
                unfiltered.returns,
                unfiltered.episode,
                n_bootstrap=n_bootstrap,
                confidence=confidence,
                rng=bootstrap_rng,
                spearman_for=[],
            )
    recommendation = recommend(table, CRITIC, REFERENCE if reference is not None else None, rule)
    env_id = env if isinstance(env, str) else _env_name(env, vec_env)
    lengths = np.array([e.info.length for e in episodes])
    settings = {
        "algorithm": type(model).__name__,
        "paradigm": str(getattr(model, "paradigm", "")),
        "phase": str(getattr(model, "phase", "")),
        "env": env_id,
        "n_episodes": int(n_episodes),
        "seed": seed,
        "gamma": gamma,
        "horizon": horizon,
        "q_agg": q_agg,
        "n_critics": int(values[CRITIC + "_members"].shape[0]),
        "tail_tol": float(tail_tol),
        "min_remaining": min_rem,
        "time_limit": limit,
        "time_limit_used": _finite_or_none(infer_time_limit([e.info for e in episodes], limit)),
        "reference_steps": int(reference_steps),
        "n_bootstrap": int(n_bootstrap),
        "confidence": float(confidence),
        "rule": dataclasses.asdict(rule or RecommendationRule()),
    }
    per_pair = {"returns": pairs.returns, "time": pairs.time, "episode": pairs.episode}
    per_pair.update({k: v for k, v in table_values.items() if "[" not in k})
    return CriticMismatchResult(
        settings=settings,
        table=table,
        all_pairs=all_pairs,
        recommendation=recommendation,
        episodes={
            "n": len(episodes),
            "mean_length": float(lengths.mean()),
            "return_mean": float(np.mean([e.rewards.sum() for e in episodes])),
            "terminated": float(np.mean([e.terminated for e in episodes])),
            "truncated": float(np.mean([e.truncated for e in episodes])),
            "success_rate": success_rate(episodes),
            "lengths": lengths.tolist(),
        },
        bias_over_time=bias_by_time(table_values[CRITIC], pairs.returns, pairs.time),
        pairs=per_pair,
    )


def _critic_values(model: Any, reference: Any, pairs: PairBatch) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(raw member arrays, the named value vectors of the metric table)."""
    policy = model.policy
    device = model.device
    q_agg = str(model.q_agg)
    members = ensemble_values(policy.critic, pairs, device)
    target_members = ensemble_values(policy.critic_target, pairs, device)
    agg = aggregate_q(th.as_tensor(members), q_agg).numpy()
    target_agg = aggregate_q(th.as_tensor(target_members), q_agg).numpy()
    raw = {CRITIC + "_members": members, TARGET + "_members": target_members, CRITIC: agg, TARGET: target_agg}
    table: dict[str, np.ndarray] = {CRITIC: agg, TARGET: target_agg}
    if reference is not None:
        ref_members = ensemble_values(reference.critic, pairs, device)
        raw[REFERENCE] = table[REFERENCE] = aggregate_q(th.as_tensor(ref_members), q_agg).numpy()
    for i, row in enumerate(members):
        table[f"{CRITIC}[{i}]"] = row
    return raw, table


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _env_name(env: Any, vec_env: VecEnv) -> str:
    try:
        spec = vec_env.get_attr("spec")[0]
    except AttributeError:
        spec = None
    if spec is not None and getattr(spec, "id", None):
        return str(spec.id)
    try:
        return type(vec_env.get_attr("unwrapped")[0]).__name__
    except AttributeError:
        return type(vec_env).__name__
