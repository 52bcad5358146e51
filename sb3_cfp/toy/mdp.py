"""The 16-state directed MDP of the paper's toy example (Appendix "Toy Example"), its exact values and datasets.

numpy only. Everything here is tabular and exact:

* the graph of the table "Possible transitions of the sixteen-state directed MDP", the rewards (terminals, base
  reward, hazards) and the edge costs of
  the table "Edge-specific costs", gamma = 0.97 (:class:`ToyMDP`, :data:`PAPER_MDP`);
* Q* by value iteration (:func:`value_iteration`) and Q^pi of any stochastic policy by one linear solve over the
  valid edges (:func:`policy_evaluation`);
* the data policies of the appendix (:func:`offline_policy`, :func:`epsilon_greedy_policy`, :func:`uniform_policy`,
  :func:`mixture_policy`) and the episode sampler that turns a policy into a transition dataset
  (:func:`sample_episodes`).

Representation. An action at ``s`` *is* its destination ``s'`` (the dynamics are deterministic), so Q is the
(16, 16) matrix ``Q[s, s']``, NaN on the pairs that are not edges. A policy is a (16, 16) row-stochastic matrix
``pi[s, s']`` whose mass lies on the valid successors; the rows of the terminals are all zero. Edge vectors follow
the order of :attr:`ToyMDP.edges` (row-major over ``(s, s')``).

Decisions on the points the appendix leaves open (Appendix "Toy Example" of the paper):

* **Terminal-edge rewards.** A transition *into* state 0 or 15 receives only the terminal reward (-8 or +12), not
  the -0.05 base reward, the hazard penalty or an edge cost. This is the literal reading of "transitions into states
  0 and 15 receive their terminal rewards"; no edge with a cost enters a terminal, and no terminal is a hazard, so
  only the base reward is affected.
* **Ties of the offline policy.** The 0.985 mass is split equally over all successors at the minimum directed
  distance to state 0; the remaining 0.015 is split uniformly over all valid successors (including the closest).
* **Ties of the greedy policy.** The (1 - eps) mass is split equally over the argmax successors (up to 1e-9); eps is
  spread uniformly over all valid successors.
* **Exact Q^pi** is the infinite-horizon value (no 80-step cap); the cap only shapes the datasets.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from functools import cached_property

import numpy as np

N_STATES: int = 16
CANVAS_SIDE: int = 4
GAMMA: float = 0.97
BAD_TERMINAL: int = 0
GOOD_TERMINAL: int = 15

#: the table "Possible transitions of the sixteen-state directed MDP": the directed successor sets N+(s).
PAPER_SUCCESSORS: tuple[tuple[int, ...], ...] = (
    (),
    (0, 2, 5, 9),
    (1, 6, 8, 11),
    (2, 7, 10, 14),
    (0, 5, 8, 11),
    (1, 4, 6, 10, 13),
    (2, 5, 7, 9, 14),
    (3, 6, 11, 13),
    (1, 4, 9, 12, 14),
    (2, 5, 8, 10, 15),
    (3, 6, 9, 11, 14),
    (4, 7, 10, 15),
    (0, 5, 8, 13),
    (4, 7, 9, 12, 14),
    (3, 6, 10, 13, 15),
    (),
)

#: the table "Edge-specific costs": c(s, s'); every other edge costs 0.
PAPER_EDGE_COSTS: dict[tuple[int, int], float] = {
    (1, 9): -0.70,
    (2, 11): +0.15,
    (3, 14): -0.40,
    (4, 11): -0.20,
    (5, 13): -0.60,
    (6, 14): +0.10,
    (7, 13): -0.30,
    (8, 1): -0.50,
    (9, 2): -0.40,
    (10, 3): -0.20,
    (11, 4): -0.60,
    (12, 5): -0.25,
    (13, 4): -0.35,
    (14, 3): -0.45,
}


@dataclasses.dataclass(frozen=True)
class ToyMDP:
    """A finite deterministic MDP whose actions are destination states (Appendix "Toy Example").

    :param successors: N+(s) for every state; an empty tuple marks a terminal
    :param terminal_rewards: reward of a transition into each terminal state
    :param edge_costs: the edge-specific costs c(s, s') (the table "Edge-specific costs")
    :param hazards: the hazard set H
    :param base_reward: reward of every transition into a nonterminal state
    :param hazard_penalty: added when the destination is a hazard
    :param gamma: discount factor
    """

    successors: tuple[tuple[int, ...], ...] = PAPER_SUCCESSORS
    terminal_rewards: tuple[tuple[int, float], ...] = ((BAD_TERMINAL, -8.0), (GOOD_TERMINAL, 12.0))
    edge_costs: tuple[tuple[tuple[int, int], float], ...] = tuple(PAPER_EDGE_COSTS.items())
    hazards: frozenset[int] = frozenset({5, 10, 12})
    base_reward: float = -0.05
    hazard_penalty: float = -1.25
    gamma: float = GAMMA

    @property
    def n_states(self) -> int:
        """Number of states."""
        return len(self.successors)

    @cached_property
    def terminal(self) -> np.ndarray:
        """(S,) bool: True for the states without successors."""
        return np.array([len(succ) == 0 for succ in self.successors], dtype=bool)

    @cached_property
    def nonterminal_states(self) -> np.ndarray:
        """(S - n_terminal,) int: the states an episode can start from, ascending."""
        return np.flatnonzero(~self.terminal)

    @cached_property
    def valid(self) -> np.ndarray:
        """(S, S) bool: ``valid[s, s']`` is True iff s -> s' is an edge."""
        mask = np.zeros((self.n_states, self.n_states), dtype=bool)
        for s, succ in enumerate(self.successors):
            mask[s, list(succ)] = True
        return mask

    @cached_property
    def edges(self) -> np.ndarray:
        """(E, 2) int: all valid edges ``(s, s')``, row-major."""
        return np.argwhere(self.valid)

    @cached_property
    def rewards(self) -> np.ndarray:
        """(S, S) float: r(s, s') on the edges (see the module docstring for terminal edges), 0 elsewhere."""
        terminal_rewards = dict(self.terminal_rewards)
        costs = dict(self.edge_costs)
        r = np.zeros((self.n_states, self.n_states))
        for s, s_next in self.edges:
            if s_next in terminal_rewards:
                r[s, s_next] = terminal_rewards[s_next]
            else:
                hazard = self.hazard_penalty if s_next in self.hazards else 0.0
                r[s, s_next] = self.base_reward + hazard + costs.get((int(s), int(s_next)), 0.0)
        return r


#: The MDP of the paper (its tables "Possible transitions of the sixteen-state directed MDP" and "Edge-specific
#: costs").
PAPER_MDP = ToyMDP()


def edge_values(mdp: ToyMDP, q: np.ndarray) -> np.ndarray:
    """Read a Q matrix on the valid edges.

    :param mdp: the MDP
    :param q: (S, S) Q matrix
    :return: (E,) values in the order of :attr:`ToyMDP.edges`
    """
    return q[mdp.edges[:, 0], mdp.edges[:, 1]]


def edges_to_matrix(mdp: ToyMDP, values: np.ndarray) -> np.ndarray:
    """Inverse of :func:`edge_values`.

    :param mdp: the MDP
    :param values: (E,) values in the order of :attr:`ToyMDP.edges`
    :return: (S, S) matrix, NaN off the edges
    """
    q = np.full((mdp.n_states, mdp.n_states), np.nan)
    q[mdp.edges[:, 0], mdp.edges[:, 1]] = values
    return q


def edge_triples(mdp: ToyMDP, q: np.ndarray) -> list[list[float]]:
    """Serialise a Q matrix as ``[s, s_next, value]`` for every valid edge (the JSON format of the experiment).

    :param mdp: the MDP
    :param q: (S, S) Q matrix
    :return: one ``[s, s_next, value]`` list per edge
    """
    return [[int(s), int(s_next), float(q[s, s_next])] for s, s_next in mdp.edges]


def greedy_backup(mdp: ToyMDP, q: np.ndarray) -> np.ndarray:
    """Apply the Bellman optimality operator once: ``r + gamma * (1 - terminal(s')) * max_a' Q(s', a')``.

    :param mdp: the MDP
    :param q: (S, S) Q matrix (values off the edges are ignored)
    :return: (S, S) backed-up Q matrix, NaN off the edges
    """
    v = np.where(mdp.valid, q, -np.inf).max(axis=1)
    v = np.where(mdp.terminal, 0.0, v)
    backed = mdp.rewards + mdp.gamma * v[None, :]
    return np.where(mdp.valid, backed, np.nan)


def value_iteration(mdp: ToyMDP, tol: float = 1e-13, max_iter: int = 100_000) -> np.ndarray:
    """Exact Q* of the MDP by value iteration (used by the post-shift actor data, Appendix "Toy Example").

    :param mdp: the MDP
    :param tol: stop when the sup-norm change of one sweep is below this
    :param max_iter: raise if not converged after this many sweeps
    :return: (S, S) Q*, NaN off the edges
    """
    q = np.where(mdp.valid, 0.0, np.nan)
    for _ in range(max_iter):
        q_new = greedy_backup(mdp, q)
        if np.nanmax(np.abs(q_new - q)) < tol:
            return q_new
        q = q_new
    raise RuntimeError(f"value iteration did not converge in {max_iter} sweeps")


def bellman_optimality_residual(mdp: ToyMDP, q: np.ndarray) -> np.ndarray:
    """``|Q - T*Q|`` on every valid edge.

    :param mdp: the MDP
    :param q: (S, S) Q matrix
    :return: (E,) absolute residuals
    """
    return np.abs(edge_values(mdp, greedy_backup(mdp, q)) - edge_values(mdp, q))


def check_policy(mdp: ToyMDP, policy: np.ndarray, atol: float = 1e-9) -> None:
    """Raise ``ValueError`` unless ``policy`` puts unit mass on the valid successors of every nonterminal state.

    :param mdp: the MDP
    :param policy: (S, S) policy matrix
    :param atol: tolerance on the row sums
    """
    if policy.shape != (mdp.n_states, mdp.n_states):
        raise ValueError(f"policy must have shape {(mdp.n_states, mdp.n_states)}, got {policy.shape}")
    if np.any(policy < 0) or np.any(policy[~mdp.valid] != 0):
        raise ValueError("policy must be non-negative and zero off the edges")
    sums = policy.sum(axis=1)
    if not np.allclose(sums[~mdp.terminal], 1.0, atol=atol):
        raise ValueError(f"policy rows of nonterminal states must sum to 1, got {sums[~mdp.terminal]}")


def policy_evaluation(mdp: ToyMDP, policy: np.ndarray) -> np.ndarray:
    """Exact Q^pi of a stochastic policy by one linear solve over all valid edges.

    With ``e = (s, s')`` ranging over the E edges, ``Q_e = r_e + gamma * (1 - terminal(s')) * sum_{s''}
    pi(s'' | s') Q_{(s', s'')}``, i.e. ``(I - gamma M) Q = r`` with ``M[e, (s', s'')] = pi(s'' | s')``.

    :param mdp: the MDP
    :param policy: (S, S) policy matrix (see :func:`check_policy`)
    :return: (S, S) Q^pi, NaN off the edges
    """
    check_policy(mdp, policy)
    edges = mdp.edges
    n_edges = len(edges)
    index = np.full((mdp.n_states, mdp.n_states), -1)
    index[edges[:, 0], edges[:, 1]] = np.arange(n_edges)
    transition = np.zeros((n_edges, n_edges))
    for e, (_, s_next) in enumerate(edges):
        for s_next2 in mdp.successors[s_next]:
            transition[e, index[s_next, s_next2]] = policy[s_next, s_next2]
    q = np.linalg.solve(np.eye(n_edges) - mdp.gamma * transition, edge_values(mdp, mdp.rewards))
    return edges_to_matrix(mdp, q)


def distances_to(mdp: ToyMDP, target: int) -> np.ndarray:
    """Shortest directed distance (number of edges) from every state to ``target``, by BFS on the reversed graph.

    :param mdp: the MDP
    :param target: the target state
    :return: (S,) float distances, ``inf`` where ``target`` is unreachable
    """
    predecessors: list[list[int]] = [[] for _ in range(mdp.n_states)]
    for s, s_next in mdp.edges:
        predecessors[s_next].append(int(s))
    dist = np.full(mdp.n_states, np.inf)
    dist[target] = 0.0
    queue = deque([target])
    while queue:
        node = queue.popleft()
        for pred in predecessors[node]:
            if np.isinf(dist[pred]):
                dist[pred] = dist[node] + 1.0
                queue.append(pred)
    return dist


def uniform_policy(mdp: ToyMDP) -> np.ndarray:
    """pi_uniform: uniform over the valid outgoing edges.

    :param mdp: the MDP
    :return: (S, S) policy matrix
    """
    counts = mdp.valid.sum(axis=1, keepdims=True)
    return np.where(mdp.valid, 1.0 / np.maximum(counts, 1), 0.0)


def _split_over(mask: np.ndarray) -> np.ndarray:
    """Unit mass split equally over the True entries of each row (rows without any True stay zero)."""
    counts = mask.sum(axis=1, keepdims=True)
    return np.where(mask, 1.0 / np.maximum(counts, 1), 0.0)


def offline_policy(mdp: ToyMDP, greed: float = 0.985, attractor: int = BAD_TERMINAL) -> np.ndarray:
    """The behaviour policy of D_off (Appendix "Toy Example"): attracted to the bad terminal.

    For every nonterminal state, ``greed`` is split equally over the successors at the minimum shortest directed
    distance to ``attractor``, and ``1 - greed`` uniformly over all valid successors.

    :param mdp: the MDP
    :param greed: "Offline-policy greed" of the table "Hyperparameters of the toy example"
    :param attractor: the state the policy heads to
    :return: (S, S) policy matrix
    """
    dist = distances_to(mdp, attractor)
    succ_dist = np.where(mdp.valid, dist[None, :], np.inf)
    closest = mdp.valid & (succ_dist == succ_dist.min(axis=1, keepdims=True))
    return greed * _split_over(closest) + (1.0 - greed) * uniform_policy(mdp)


def epsilon_greedy_policy(mdp: ToyMDP, q: np.ndarray, epsilon: float = 0.05, tie_atol: float = 1e-9) -> np.ndarray:
    """Epsilon-greedy w.r.t. a Q matrix (D_actor uses it with the exact Q*, eps = 0.05; Appendix "Toy Example").

    :param mdp: the MDP
    :param q: (S, S) Q matrix
    :param epsilon: mass spread uniformly over all valid successors
    :param tie_atol: successors within this of the max share the greedy mass equally
    :return: (S, S) policy matrix
    """
    q_valid = np.where(mdp.valid, q, -np.inf)
    best = mdp.valid & (q_valid >= q_valid.max(axis=1, keepdims=True) - tie_atol)
    return (1.0 - epsilon) * _split_over(best) + epsilon * uniform_policy(mdp)


def mixture_policy(first: np.ndarray, second: np.ndarray, weight_second: float) -> np.ndarray:
    """``(1 - w) * first + w * second`` (D_replay: 0.70 near-optimal + 0.30 uniform).

    :param first: (S, S) policy matrix
    :param second: (S, S) policy matrix
    :param weight_second: the mixture weight w of ``second``
    :return: (S, S) policy matrix
    """
    return (1.0 - weight_second) * first + weight_second * second


@dataclasses.dataclass(frozen=True)
class Transitions:
    """A flat transition dataset of the toy MDP; the action of a transition is its destination ``next_states``.

    :param states: (N,) int s
    :param next_states: (N,) int s' (= the action)
    :param rewards: (N,) float r(s, s')
    :param dones: (N,) float 1 where the TD target must not bootstrap: s' terminal *or* the episode was truncated
    :param truncated: (N,) bool True on the transitions cut by the episode cap (s' nonterminal)
    :param n_episodes: number of episodes the transitions came from
    """

    states: np.ndarray
    next_states: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    truncated: np.ndarray
    n_episodes: int

    def __len__(self) -> int:
        return int(self.states.shape[0])


def sample_actions(policy: np.ndarray, states: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Draw one destination per state from a policy matrix (inverse-CDF sampling).

    :param policy: (S, S) policy matrix
    :param states: (B,) int nonterminal states
    :param rng: numpy generator
    :return: (B,) int destinations, always valid
    """
    cdf = np.cumsum(policy[states], axis=1)
    u = rng.random(states.shape[0])
    # First index whose CDF exceeds u: never an entry of zero mass.
    actions = (cdf <= u[:, None]).sum(axis=1)
    # u can exceed the last CDF value by rounding: fall back on the last successor with mass.
    last = policy.shape[1] - 1 - np.argmax(policy[states][:, ::-1] > 0, axis=1)
    return np.minimum(actions, last)


def sample_episodes(
    mdp: ToyMDP, policy: np.ndarray, n_episodes: int, max_length: int, rng: np.random.Generator
) -> Transitions:
    """Roll out ``n_episodes`` episodes of ``policy`` (Appendix "Toy Example", "Each dataset contains 35,000 episodes").

    Each episode starts from a uniformly drawn nonterminal state and ends at a terminal or after ``max_length``
    transitions; the truncated last transition is marked done (terminal in the TD mask).

    :param mdp: the MDP
    :param policy: (S, S) policy matrix
    :param n_episodes: number of episodes
    :param max_length: maximum number of transitions per episode
    :param rng: numpy generator
    :return: the transitions, time-major (all first steps, then all second steps, ...)
    """
    check_policy(mdp, policy)
    current = rng.choice(mdp.nonterminal_states, size=n_episodes)
    alive = np.arange(n_episodes)
    chunks: list[tuple[np.ndarray, ...]] = []
    for step in range(max_length):
        if alive.size == 0:
            break
        s = current[alive]
        s_next = sample_actions(policy, s, rng)
        terminal = mdp.terminal[s_next]
        truncated = ~terminal & (step == max_length - 1)
        chunks.append((s, s_next, mdp.rewards[s, s_next], terminal | truncated, truncated))
        current[alive] = s_next
        alive = alive[~terminal]
    states, next_states, rewards, dones, truncated = (np.concatenate(parts) for parts in zip(*chunks))
    return Transitions(
        states=states,
        next_states=next_states,
        rewards=rewards,
        dones=dones.astype(np.float64),
        truncated=truncated,
        n_episodes=n_episodes,
    )
