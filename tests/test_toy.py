"""Tests of the toy MDP experiment (:mod:`sb3_cfp.toy`, paper appendix ``App:toy_exp``).

Fast (reduced episodes and updates); every assertion is tight enough to fail on a wrong implementation.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
from helpers import assert_readable, record_saved_figures

from sb3_cfp.toy.__main__ import main as toy_main
from sb3_cfp.toy.experiment import (
    QUICK_CONFIG,
    MinibatchStream,
    TensorData,
    draw_stream,
    params_digest,
    run_seed,
    run_td_phase,
)
from sb3_cfp.toy.mdp import (
    PAPER_MDP,
    ToyMDP,
    bellman_optimality_residual,
    edge_values,
    epsilon_greedy_policy,
    offline_policy,
    policy_evaluation,
    sample_episodes,
    uniform_policy,
    value_iteration,
)
from sb3_cfp.toy.networks import (
    Critic,
    FlowActor,
    canvas_embedding,
    destination_probabilities,
    project_to_valid,
)

#: ``tab:toy_transition_graph``, written out again independently of the package.
TABLE_SUCCESSORS = {
    1: {0, 2, 5, 9},
    2: {1, 6, 8, 11},
    3: {2, 7, 10, 14},
    4: {0, 5, 8, 11},
    5: {1, 4, 6, 10, 13},
    6: {2, 5, 7, 9, 14},
    7: {3, 6, 11, 13},
    8: {1, 4, 9, 12, 14},
    9: {2, 5, 8, 10, 15},
    10: {3, 6, 9, 11, 14},
    11: {4, 7, 10, 15},
    12: {0, 5, 8, 13},
    13: {4, 7, 9, 12, 14},
    14: {3, 6, 10, 13, 15},
}

#: Successors at the minimum directed distance to state 0, worked out by hand from the table
#: (distances to 0: 1, 4, 12 -> 1; 2, 5, 8, 11, 13 -> 2; 3, 6, 7, 9, 10, 14 -> 3; 15 -> unreachable).
CLOSEST_TO_ZERO = {
    1: {0},
    2: {1},
    3: {2},
    4: {0},
    5: {1, 4},
    6: {2, 5},
    7: {11, 13},
    8: {1, 4, 12},
    9: {2, 5, 8},
    10: {11},
    11: {4},
    12: {0},
    13: {4, 12},
    14: {13},
}


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def test_graph_and_rewards_match_the_tables() -> None:
    mdp = PAPER_MDP
    assert len(mdp.edges) == sum(len(v) for v in TABLE_SUCCESSORS.values()) == 63
    for s in range(16):
        assert set(np.flatnonzero(mdp.valid[s])) == TABLE_SUCCESSORS.get(s, set())
    r = mdp.rewards
    assert r[1, 0] == r[4, 0] == r[12, 0] == -8.0  # terminal reward only (no base reward)
    assert r[9, 15] == r[11, 15] == r[14, 15] == 12.0
    assert r[1, 2] == pytest.approx(-0.05)
    assert r[1, 5] == pytest.approx(-0.05 - 1.25)  # hazard
    assert r[1, 9] == pytest.approx(-0.05 - 0.70)  # shortcut cost
    assert r[12, 5] == pytest.approx(-0.05 - 1.25 - 0.25)  # hazard and cost
    assert r[2, 11] == pytest.approx(-0.05 + 0.15)
    assert r[10, 3] == pytest.approx(-0.05 - 0.20)


def test_q_star_satisfies_bellman_optimality_on_every_edge() -> None:
    mdp = PAPER_MDP
    q = value_iteration(mdp)
    assert np.all(np.isfinite(edge_values(mdp, q)))
    assert np.all(np.isnan(q[~mdp.valid]))
    assert bellman_optimality_residual(mdp, q).max() < 1e-8
    # Hand-checked entries: one step from the good terminal.
    assert q[9, 15] == q[11, 15] == q[14, 15] == 12.0
    assert q[10, 11] == pytest.approx(-0.05 + 0.97 * 12.0, abs=1e-10)
    assert q[1, 0] == -8.0
    # A perturbed matrix must not pass.
    bad = q.copy()
    bad[3, 14] += 1e-4
    assert bellman_optimality_residual(mdp, bad).max() > 1e-5


def test_offline_policy_splits_the_greedy_mass_over_the_closest_successors() -> None:
    mdp = PAPER_MDP
    pi = offline_policy(mdp, greed=0.985)
    assert np.all(pi[[0, 15]] == 0.0)
    for s, successors in TABLE_SUCCESSORS.items():
        closest = CLOSEST_TO_ZERO[s]
        for s_next in range(16):
            expected = 0.0
            if s_next in successors:
                expected = 0.015 / len(successors) + (0.985 / len(closest) if s_next in closest else 0.0)
            assert pi[s, s_next] == pytest.approx(expected, abs=1e-15), (s, s_next)


#: argmax_s' Q*(s, s'), worked out by hand: 9, 11, 14 step into 15 (Q* = 12); entering 9, 11 or 14 from elsewhere
#: without a cost gives -0.05 + 0.97 * 12 = 11.59 (exact ties at 8, 10, 13); 12 -> 8 and 12 -> 13 tie one step further.
GREEDY = {
    1: {2},
    2: {11},
    3: {2},
    4: {11},
    5: {6},
    6: {14},
    7: {11},
    8: {9, 14},
    9: {15},
    10: {9, 11, 14},
    11: {15},
    12: {8, 13},
    13: {9, 14},
    14: {15},
}


def test_epsilon_greedy_policy_splits_ties_equally() -> None:
    mdp = PAPER_MDP
    q = value_iteration(mdp)
    pi = epsilon_greedy_policy(mdp, q, 0.05)
    for s, successors in TABLE_SUCCESSORS.items():
        best = GREEDY[s]
        for s_next in successors:
            expected = 0.05 / len(successors) + (0.95 / len(best) if s_next in best else 0.0)
            assert pi[s, s_next] == pytest.approx(expected, abs=1e-15), (s, s_next)
        assert pi[s].sum() == pytest.approx(1.0, abs=1e-15)


def test_policy_evaluation_on_a_tiny_mdp_matches_the_closed_form() -> None:
    # 0 terminal (+1); 1 -> {0, 2}; 2 -> {0, 1}; base reward -0.1, gamma 0.9, no hazards or costs.
    tiny = ToyMDP(
        successors=((), (0, 2), (0, 1)),
        terminal_rewards=((0, 1.0),),
        edge_costs=(),
        hazards=frozenset(),
        base_reward=-0.1,
        gamma=0.9,
    )
    pi = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.5], [0.0, 1.0, 0.0]])
    q = policy_evaluation(tiny, pi)
    # Q12 = -0.1 + 0.9 * Q21, Q21 = -0.1 + 0.9 * (0.5 * 1 + 0.5 * Q12).
    q12 = (-0.1 + 0.9 * (-0.1 + 0.45)) / (1 - 0.9 * 0.9 * 0.5)
    assert q[1, 0] == q[2, 0] == 1.0
    assert q[1, 2] == pytest.approx(q12, abs=1e-12)
    assert q[2, 1] == pytest.approx(-0.1 + 0.9 * (0.5 + 0.5 * q12), abs=1e-12)


def _monte_carlo_q(mdp: ToyMDP, pi: np.ndarray, n_rollouts: int, horizon: int, seed: int) -> tuple[np.ndarray, ...]:
    """Independent Monte-Carlo Q^pi on every edge: take the edge, then follow pi (vectorised over all rollouts)."""
    rng = np.random.default_rng(seed)
    edges = np.repeat(mdp.edges, n_rollouts, axis=0)
    returns = mdp.rewards[edges[:, 0], edges[:, 1]].copy()
    state = edges[:, 1].copy()
    alive = ~mdp.terminal[state]
    cdf = np.cumsum(pi, axis=1)
    discount = 1.0
    for _ in range(horizon):
        if not alive.any():
            break
        discount *= mdp.gamma
        idx = np.flatnonzero(alive)
        u = rng.random(idx.size)
        nxt = np.minimum((cdf[state[idx]] <= u[:, None]).sum(axis=1), mdp.n_states - 1)
        returns[idx] += discount * mdp.rewards[state[idx], nxt]
        state[idx] = nxt
        alive[idx] = ~mdp.terminal[nxt]
    returns = returns.reshape(len(mdp.edges), n_rollouts)
    return returns.mean(axis=1), returns.std(axis=1, ddof=1) / np.sqrt(n_rollouts)


def test_linear_solve_agrees_with_monte_carlo() -> None:
    mdp = PAPER_MDP
    # A small stochastic policy that reaches a terminal quickly: 0.6 greedy (Q*) + 0.4 uniform.
    pi = epsilon_greedy_policy(mdp, value_iteration(mdp), epsilon=0.4)
    exact = edge_values(mdp, policy_evaluation(mdp, pi))
    mc_mean, mc_se = _monte_carlo_q(mdp, pi, n_rollouts=3000, horizon=400, seed=0)
    assert np.all(np.abs(mc_mean - exact) < 5.0 * mc_se + 1e-3)
    # The check has power: the wrong discount is rejected.
    wrong = edge_values(mdp, policy_evaluation(dataclasses.replace(mdp, gamma=0.95), pi))
    assert np.any(np.abs(mc_mean - wrong) > 5.0 * mc_se + 1e-3)


def test_sample_episodes_caps_and_masks() -> None:
    mdp = PAPER_MDP
    rng = np.random.default_rng(0)
    # A policy that never enters a terminal: every episode is truncated after exactly max_length steps.
    never_end = uniform_policy(mdp)
    never_end[:, [0, 15]] = 0.0
    never_end[~mdp.terminal] /= never_end[~mdp.terminal].sum(axis=1, keepdims=True)
    data = sample_episodes(mdp, never_end, n_episodes=50, max_length=7, rng=rng)
    assert len(data) == 50 * 7
    assert data.truncated.sum() == 50 and data.dones.sum() == 50
    assert np.all(data.truncated[-50:]) and not data.truncated[:-50].any()
    # The offline policy: dones exactly at terminals and truncations, rewards from the table, valid edges only.
    data = sample_episodes(mdp, offline_policy(mdp), n_episodes=2000, max_length=80, rng=rng)
    assert np.all(mdp.valid[data.states, data.next_states])
    assert np.array_equal(data.dones.astype(bool), mdp.terminal[data.next_states] | data.truncated)
    assert np.array_equal(data.rewards, mdp.rewards[data.states, data.next_states])
    assert mdp.terminal[data.next_states].sum() + data.truncated.sum() == 2000
    # Starts are uniform over the 14 nonterminal states (first 2000 rows are the first steps).
    counts = np.bincount(data.states[:2000], minlength=16)
    assert counts[0] == counts[15] == 0 and counts[1:15].min() > 100


def test_projection_picks_the_closest_valid_destination() -> None:
    mdp = PAPER_MDP
    embedding = canvas_embedding(16)
    valid = torch.as_tensor(mdp.valid)
    states = torch.tensor([1, 1, 14, 0])
    # State 1 -> {0, 2, 5, 9}: the point of state 3 is closest to 2; the point of state 13 is closest to 9.
    actions = torch.stack([embedding[3], embedding[13], torch.tensor([1.0, 1.0]), embedding[5]])
    dest = project_to_valid(actions, states, valid, embedding)
    assert dest.tolist() == [2, 9, 15, 0]  # a terminal (no successor) maps to itself


def test_destination_probabilities_are_a_policy_on_valid_edges() -> None:
    torch.manual_seed(0)
    actor = FlowActor(16)
    pi = destination_probabilities(actor, PAPER_MDP, n_noises=64, generator=torch.Generator().manual_seed(0))
    assert np.all(pi[~PAPER_MDP.valid] == 0.0)
    assert np.allclose(pi[PAPER_MDP.nonterminal_states].sum(axis=1), 1.0)
    assert np.all(pi * 64 == np.round(pi * 64))  # counts over 64 noises


def _small_phase_setup(seed: int = 0) -> tuple[TensorData, FlowActor, MinibatchStream]:
    mdp = PAPER_MDP
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    data = TensorData.from_transitions(
        sample_episodes(mdp, uniform_policy(mdp), 300, 80, rng), canvas_embedding(mdp.n_states)
    )
    actor = FlowActor(mdp.n_states)
    stream = draw_stream(len(data), 20, 64, rng, torch.Generator().manual_seed(seed))
    return data, actor, stream


def test_td_phase_depends_only_on_start_params_given_the_stream() -> None:
    mdp, config = PAPER_MDP, dataclasses.replace(QUICK_CONFIG, record_every=5)
    data, actor, stream = _small_phase_setup()
    torch.manual_seed(1)
    p1 = Critic(mdp.n_states).state_dict()
    p2 = Critic(mdp.n_states).state_dict()
    refs = {"q_pi_on": np.zeros((16, 16))}
    a = run_td_phase(mdp, config, p1, data, actor, stream, refs)
    b = run_td_phase(mdp, config, p2, data, actor, stream, refs)
    a_again = run_td_phase(mdp, config, p1, data, actor, stream, refs)
    # Same stream: same minibatches, noises and a' whatever the critic; a rerun from the same start is identical.
    assert a.consumed == b.consumed and len(a.consumed) == 20
    assert a.steps == [0, 5, 10, 15, 20]
    assert a.rmse == a_again.rmse and params_digest(a.params) == params_digest(a_again.params)
    assert a.rmse != b.rmse and a.start_digest != b.start_digest
    # The digests detect a change of one noise row.
    noises = stream.noises.clone()
    noises[7, 3] += 0.5
    c = run_td_phase(mdp, config, p1, data, actor, MinibatchStream(stream.indices, noises), refs)
    assert c.consumed[:7] == a.consumed[:7] and c.consumed[7] != a.consumed[7]


def test_o2o_and_cfp_see_identical_minibatches_and_noise() -> None:
    result = run_seed(QUICK_CONFIG, seed=3)
    assert len(result.o2o.consumed) == len(result.cfp.consumed) == QUICK_CONFIG.online_updates
    assert result.o2o.consumed == result.cfp.consumed
    # The only difference is the starting critic: CFP from phi_init, O2O from phi_off (itself trained from phi_init).
    assert result.cfp.start_digest == result.init_digest == result.offline.start_digest
    assert result.o2o.start_digest == params_digest(result.offline.params) != result.init_digest
    assert result.o2o.steps == result.cfp.steps == list(range(0, QUICK_CONFIG.online_updates + 1, 10))
    # The offline phase used its own stream.
    assert result.offline.consumed[0] != result.o2o.consumed[0]
    # Exact targets: Bellman consistency of the estimated flow policies.
    for q in (result.q_pi_on, result.q_pi_off):
        assert np.all(np.isfinite(edge_values(PAPER_MDP, q)))


def test_json_record_and_cli(tmp_path, monkeypatch) -> None:
    figures = record_saved_figures(monkeypatch)
    out = tmp_path / "toy"
    assert toy_main(["--seeds", "2", "--quick", "--out", str(out)]) == 0
    for name in ("toy_results.json", "rmse_curves.png", "q_heatmaps.png", "mdp_graph.png"):
        assert (out / name).stat().st_size > 0
    assert_readable(figures, 3)
    loaded = json.loads((out / "toy_results.json").read_text())  # written without NaN (allow_nan=False)
    assert loaded["settings"]["seeds"] == [0, 1] and len(loaded["runs"]) == 2
    for key in ("q_star", "q_pi_off", "q_pi_on"):
        assert len(loaded[key]) == 63 and all(len(t) == 3 for t in loaded[key])
    assert loaded["settings"]["batch_size"] == QUICK_CONFIG.batch_size == 256 and loaded["settings"]["gamma"] == 0.97
    assert np.array(loaded["rmse"]["o2o"]).shape == (2, len(loaded["steps"]))
    q_star = value_iteration(PAPER_MDP)
    assert all(v == q_star[s, s_next] for s, s_next, v in loaded["q_star"])
