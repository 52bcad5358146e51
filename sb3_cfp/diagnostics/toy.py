"""Validation of the critic-mismatch diagnostic on the toy MDP, where Q^pi and the returns' moments are exact.

The adapter rolls a policy *matrix* of :mod:`sb3_cfp.toy.mdp` out (the same matrix whose Q^pi the linear solve
gives, so "exact" is exact for the policy that acts), reads tabular critics ``Q[s, s']`` on the visited pairs and
calls the same :func:`~sb3_cfp.diagnostics.core.bootstrap_metrics` as the SB3 path. Observations are the state
index, actions the destination (one action per pair, h = 1).

:func:`exact_errors` gives the population values the diagnostic estimates, for the same start distribution
(uniform over the nonterminal states, as :func:`sb3_cfp.toy.mdp.sample_episodes`), episode cap and truncation
rule: with ``d_t(e)`` the probability that edge e is taken at step t and ``W`` the kept steps,

- ``bias_vs_q_pi = sum_{t in W, e} d_t(e) (Q(e) - Q^pi(e)) / sum d_t(e)`` (what a user wants to know),
- ``bias_vs_returns``: the same with the capped expected return ``m_{T-t}(e)`` in place of ``Q^pi`` (what the
  Monte-Carlo mean estimates; it differs by the tail the truncation rule bounds),
- ``mse_vs_q_pi`` and ``mse_to_returns = sum d_t(e) [(Q - m_{T-t})^2 + Var_{T-t}(e)] / sum d_t(e)``,

computed by finite-horizon recursions of the first two moments of the capped return.
:func:`toy_validation` runs the toy pipeline (:func:`sb3_cfp.toy.experiment.run_seed`) and measures the critic
of the O2O and CFP arms (with ``online_updates = 0`` the ones each paradigm *starts* online with: phi_off and
phi_init) and, as the reference of the recommendation rule, a warm-up critic (a fresh critic trained on D_off
with pi_hat_on in the TD target,
:func:`warmup_critic`), against the online actor pi_hat_on; :func:`coverage` repeats the diagnostic to measure
how often its CIs contain the exact values.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np

from sb3_cfp.diagnostics.core import (
    Episode,
    MetricTable,
    bootstrap_metrics,
    build_pairs,
    min_remaining_steps,
)
from sb3_cfp.toy.experiment import ToyConfig
from sb3_cfp.toy.mdp import ToyMDP, check_policy, edge_values, sample_actions

#: Toy settings of the validation test: enough offline TD updates for phi_off to become pessimistic and enough
#: actor-shift updates for pi_hat_on to head for the good terminal, in about 2.5 s; no online updates, so the
#: O2O and CFP critics are the ones each paradigm *starts* online with (phi_off and phi_init).
VALIDATION_CONFIG = ToyConfig(
    batch_size=128,
    offline_episodes=1_000,
    actor_episodes=1_000,
    replay_episodes=100,
    offline_flow_updates=150,
    offline_critic_updates=200,
    actor_shift_updates=150,
    online_updates=0,
    n_policy_noises=512,
)


def rollout_toy(
    mdp: ToyMDP, policy: np.ndarray, n_episodes: int, max_length: int, rng: np.random.Generator
) -> list[Episode]:
    """Episodes of a policy matrix from uniformly drawn nonterminal states, capped at ``max_length`` steps.

    :param mdp: the MDP
    :param policy: (S, S) policy matrix
    :param n_episodes: number of episodes
    :param max_length: cap (a capped episode is *truncated*)
    :param rng: numpy generator
    :return: episodes with observation = state index and action = destination, as (T, 1) float arrays
    """
    check_policy(mdp, policy)
    episodes = []
    for s in rng.choice(mdp.nonterminal_states, size=n_episodes):
        states, dests, rewards = [], [], []
        terminated = False
        for _ in range(max_length):
            s_next = int(sample_actions(policy, np.array([s]), rng)[0])
            states.append(s)
            dests.append(s_next)
            rewards.append(mdp.rewards[s, s_next])
            s = s_next
            if mdp.terminal[s]:
                terminated = True
                break
        episodes.append(
            Episode(
                observations=np.asarray(states, np.float32)[:, None],
                actions=np.asarray(dests, np.float32)[:, None],
                rewards=np.asarray(rewards, np.float64),
                terminated=terminated,
                truncated=not terminated,
            )
        )
    return episodes


def toy_metrics(
    mdp: ToyMDP,
    policy: np.ndarray,
    critics: Mapping[str, np.ndarray],
    n_episodes: int,
    max_length: int,
    rng: np.random.Generator,
    tail_tol: float = 0.05,
    gaps: tuple[tuple[str, str], ...] = (),
    n_bootstrap: int = 1000,
    confidence: float = 0.95,
    interval: str = "bca",
) -> MetricTable:
    """The diagnostic on the toy MDP: roll ``policy`` out, read each tabular critic on the visited pairs.

    :param mdp: the MDP
    :param policy: (S, S) policy matrix that acts
    :param critics: name -> (S, S) Q matrix
    :param n_episodes: episodes
    :param max_length: episode cap
    :param rng: numpy generator (rollouts and bootstrap)
    :param tail_tol: truncation rule
    :param gaps: critic pairs whose metric differences are reported
    :param n_bootstrap: episode resamples
    :param confidence: CI level
    :param interval: 'bca' or 'percentile'
    :return: the metric table
    """
    episodes = rollout_toy(mdp, policy, n_episodes, max_length, rng)
    pairs = build_pairs(episodes, 1, mdp.gamma, min_remaining_steps(mdp.gamma, tail_tol), max_length)
    s = pairs.observations[:, 0].astype(int)
    a = pairs.chunks[:, 0].astype(int)
    values = {name: np.asarray(q)[s, a] for name, q in critics.items()}
    return bootstrap_metrics(
        values, pairs.returns, pairs.episode, gaps, n_bootstrap, confidence, rng, interval=interval
    )


def _edge_transition(mdp: ToyMDP, policy: np.ndarray) -> np.ndarray:
    """(E, E) ``P[e, e'] = pi(s'' | s')`` for ``e = (s, s')``, ``e' = (s', s'')``; rows of terminal ``s'`` are 0."""
    edges = mdp.edges
    index = np.full((mdp.n_states, mdp.n_states), -1)
    index[edges[:, 0], edges[:, 1]] = np.arange(len(edges))
    transition = np.zeros((len(edges), len(edges)))
    for e, (_, s_next) in enumerate(edges):
        for s2 in mdp.successors[s_next]:
            transition[e, index[s_next, s2]] = policy[s_next, s2]
    return transition


def exact_errors(
    mdp: ToyMDP,
    policy: np.ndarray,
    q_pi: np.ndarray,
    critics: Mapping[str, np.ndarray],
    max_length: int,
    tail_tol: float = 0.05,
) -> dict[str, dict[str, float]]:
    """Population values of the diagnostic's metrics (see the module docstring), per critic.

    :param mdp: the MDP
    :param policy: (S, S) policy matrix that acts
    :param q_pi: (S, S) exact Q^pi of that policy (:func:`sb3_cfp.toy.mdp.policy_evaluation`)
    :param critics: name -> (S, S) Q matrix
    :param max_length: episode cap of the rollouts
    :param tail_tol: truncation rule of the rollouts
    :return: name -> ``bias_vs_q_pi``, ``bias_vs_returns``, ``mse_vs_q_pi``, ``mse_to_returns``
    """
    edges = mdp.edges
    transition = _edge_transition(mdp, policy)
    r = edge_values(mdp, mdp.rewards)
    # d_t(e): start uniform over nonterminals, then follow the policy until a terminal.
    start = np.zeros(mdp.n_states)
    start[mdp.nonterminal_states] = 1.0 / len(mdp.nonterminal_states)
    d = start[edges[:, 0]] * policy[edges[:, 0], edges[:, 1]]
    # m_R, M_R: first and second moments of the return of an edge with R steps left (R = 1 .. max_length).
    m = np.zeros((max_length + 1, len(edges)))
    m2 = np.zeros((max_length + 1, len(edges)))
    g = mdp.gamma
    for rem in range(1, max_length + 1):
        nxt, nxt2 = transition @ m[rem - 1], transition @ m2[rem - 1]
        m[rem] = r + g * nxt
        m2[rem] = r**2 + 2 * g * r * nxt + g**2 * nxt2
    var = np.maximum(m2 - m**2, 0.0)
    min_rem = min_remaining_steps(g, tail_tol)
    q_pi_e = edge_values(mdp, q_pi)
    sums: dict[str, np.ndarray] = {name: np.zeros(4) for name in critics}
    q_e = {name: edge_values(mdp, np.asarray(q)) for name, q in critics.items()}
    total = 0.0
    for t in range(max_length):
        if max_length - t >= min_rem:
            rem = max_length - t
            total += d.sum()
            for name, q in q_e.items():
                sums[name] += [
                    d @ (q - q_pi_e),
                    d @ (q - m[rem]),
                    d @ (q - q_pi_e) ** 2,
                    d @ ((q - m[rem]) ** 2 + var[rem]),
                ]
        d = d @ transition
    keys = ("bias_vs_q_pi", "bias_vs_returns", "mse_vs_q_pi", "mse_to_returns")
    return {name: dict(zip(keys, (s / total).tolist())) for name, s in sums.items()}


def warmup_critic(
    mdp: ToyMDP,
    config: ToyConfig,
    start_params: dict[str, Any],
    policy: np.ndarray,
    n_updates: int,
    seed: int,
) -> np.ndarray:
    """The toy analogue of a CFP warm-up critic: from ``start_params``, TD updates on a fresh sample of D_off with
    ``a' ~ policy`` (the online actor) in the target; the analogue of :func:`~sb3_cfp.diagnostics.reference_policy`.

    :param mdp: the MDP
    :param config: toy settings (D_off size and policy, batch size, learning rate, tau)
    :param start_params: the critic's starting parameters (a fresh initialisation: phi_init)
    :param policy: (S, S) policy matrix of the TD target (pi_hat_on)
    :param n_updates: TD updates
    :param seed: seed of the data sample, minibatches and a'
    :return: (S, S) Q matrix of the trained critic
    """
    import torch

    from sb3_cfp.toy.experiment import TensorData
    from sb3_cfp.toy.mdp import offline_policy, sample_episodes
    from sb3_cfp.toy.networks import Critic, canvas_embedding, clone_module, critic_matrix, td_update

    rng = np.random.default_rng(seed)
    embedding = canvas_embedding(mdp.n_states)
    data = sample_episodes(
        mdp, offline_policy(mdp, config.offline_greed), config.offline_episodes, config.max_episode_length, rng
    )
    tensors = TensorData.from_transitions(data, embedding)
    critic = Critic(mdp.n_states, hidden_dim=config.critic_hidden_dim)
    critic.load_state_dict(start_params)
    target = clone_module(critic)
    optimizer = torch.optim.Adam(critic.parameters(), lr=config.critic_lr)
    for _ in range(n_updates):
        batch = tensors.batch(rng.integers(0, len(tensors), size=config.batch_size))
        next_states = batch["next_states"].numpy()
        terminal = mdp.terminal[next_states]
        sampled = sample_actions(policy, np.where(terminal, mdp.nonterminal_states[0], next_states), rng)
        next_actions = torch.as_tensor(np.where(terminal, next_states, sampled), dtype=torch.int64)
        td_update(critic, target, optimizer, batch, embedding[next_actions], mdp.gamma, config.tau)
    return critic_matrix(critic, mdp)


@dataclasses.dataclass
class ToyValidation:
    """The diagnostic and the exact values for the O2O and CFP starting critics of one toy run.

    :param table: the diagnostic's metrics (critics ``o2o``, ``cfp``, ``warmup``; gaps ``o2o - cfp`` and
        ``o2o - warmup``)
    :param exact: :func:`exact_errors` of both critics
    :param rmse_all_edges: the toy experiment's own metric (unweighted RMSE to Q^pi_on over all edges)
    :param settings: episodes, cap, seeds, truncation rule
    """

    table: MetricTable
    exact: dict[str, dict[str, float]]
    rmse_all_edges: dict[str, float]
    settings: dict[str, Any]


def toy_validation(
    config: ToyConfig = VALIDATION_CONFIG,
    seed: int = 0,
    n_episodes: int = 200,
    max_length: int = 200,
    diagnostic_seed: int = 1,
    tail_tol: float = 0.05,
    n_bootstrap: int = 1000,
    warmup_updates: int | None = None,
) -> tuple[ToyValidation, Any]:
    """Run the toy pipeline and the diagnostic on its O2O and CFP critics against pi_hat_on.

    :param config: toy settings (their ``online_updates`` decide whether the O2O/CFP critics are the starting ones)
    :param seed: seed of the toy pipeline
    :param n_episodes: diagnostic episodes
    :param max_length: diagnostic episode cap
    :param diagnostic_seed: seed of the diagnostic's rollouts and bootstrap
    :param tail_tol: truncation rule
    :param n_bootstrap: episode resamples
    :param warmup_updates: TD updates of the ``warmup`` critic (default: ``config.offline_critic_updates``, the
        offline critic's budget, so that the two differ only in the actor of the TD target)
    :return: (the validation record, the toy pipeline's :class:`~sb3_cfp.toy.experiment.SeedResult`)
    """
    import torch

    from sb3_cfp.toy.experiment import run_seed
    from sb3_cfp.toy.mdp import PAPER_MDP
    from sb3_cfp.toy.networks import Critic

    result = run_seed(config, seed)
    critics = {"o2o": result.o2o.q, "cfp": result.cfp.q}
    # The reference: a fresh critic warmed up on D_off for pi_hat_on (a new initialisation, so that it exists
    # whether or not the arms have trained online).
    torch.manual_seed(10_000 + seed)
    fresh = Critic(PAPER_MDP.n_states, hidden_dim=config.critic_hidden_dim).state_dict()
    n_warmup = config.offline_critic_updates if warmup_updates is None else warmup_updates
    critics["warmup"] = warmup_critic(PAPER_MDP, config, fresh, result.pi_hat_on, n_warmup, seed=10_000 + seed)
    gaps = (("o2o", "cfp"), ("o2o", "warmup"))
    rng = np.random.default_rng(diagnostic_seed)
    table = toy_metrics(
        PAPER_MDP,
        result.pi_hat_on,
        critics,
        n_episodes,
        max_length,
        rng,
        tail_tol,
        gaps=gaps,
        n_bootstrap=n_bootstrap,
    )
    exact = exact_errors(PAPER_MDP, result.pi_hat_on, result.q_pi_on, critics, max_length, tail_tol)
    q_pi = edge_values(PAPER_MDP, result.q_pi_on)
    rmse = {k: float(np.sqrt(np.mean((edge_values(PAPER_MDP, q) - q_pi) ** 2))) for k, q in critics.items()}
    settings = {
        "toy_seed": seed,
        "n_episodes": n_episodes,
        "max_length": max_length,
        "diagnostic_seed": diagnostic_seed,
        "tail_tol": tail_tol,
        "online_updates": config.online_updates,
        "warmup_updates": n_warmup,
    }
    return ToyValidation(table=table, exact=exact, rmse_all_edges=rmse, settings=settings), result


def coverage(
    mdp: ToyMDP,
    policy: np.ndarray,
    q_pi: np.ndarray,
    critics: Mapping[str, np.ndarray],
    n_reps: int,
    n_episodes: int,
    max_length: int,
    seed: int = 0,
    tail_tol: float = 0.05,
    n_bootstrap: int = 500,
    interval: str = "bca",
) -> dict[str, float]:
    """How often the diagnostic's CIs contain the exact values, over ``n_reps`` independent rollout sets.

    :param mdp: the MDP
    :param policy: (S, S) policy matrix that acts
    :param q_pi: its exact Q^pi
    :param critics: two named (S, S) critics ``a``, ``b``; the gap ``a - b`` is checked too
    :param n_reps: repetitions
    :param n_episodes: episodes per repetition
    :param max_length: episode cap
    :param seed: seed of the repetitions
    :param tail_tol: truncation rule
    :param n_bootstrap: resamples per repetition
    :param interval: 'bca' or 'percentile'
    :return: coverage fractions: ``<critic>/bias`` (vs Q^pi), ``<critic>/mse`` (vs the exact MSE to returns),
        ``gap/mse`` (vs the exact MSE gap to Q^pi) and ``gap/mse_sign`` (the CI excludes 0 on the exact side)
    """
    names = list(critics)
    if len(names) != 2:
        raise ValueError("coverage compares exactly two critics")
    a, b = names
    exact = exact_errors(mdp, policy, q_pi, critics, max_length, tail_tol)
    exact_gap = exact[a]["mse_vs_q_pi"] - exact[b]["mse_vs_q_pi"]
    rng = np.random.default_rng(seed)
    hits: dict[str, int] = {}

    def add(key: str, ok: bool) -> None:
        hits[key] = hits.get(key, 0) + int(ok)

    for _ in range(n_reps):
        table = toy_metrics(
            mdp,
            policy,
            critics,
            n_episodes,
            max_length,
            rng,
            tail_tol,
            gaps=((a, b),),
            n_bootstrap=n_bootstrap,
            interval=interval,
        )
        for name in names:
            add(f"{name}/bias", table.estimates[name]["bias"].contains(exact[name]["bias_vs_q_pi"]))
            add(f"{name}/mse", table.estimates[name]["mse"].contains(exact[name]["mse_to_returns"]))
        gap = table.gaps[f"{a} - {b}"]["mse"]
        add("gap/mse", gap.contains(exact_gap))
        add("gap/mse_sign", (gap.low > 0) if exact_gap > 0 else (gap.high < 0))
    return {k: v / n_reps for k, v in hits.items()}
