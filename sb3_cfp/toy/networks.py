"""The toy example's flow actor and critic, and their updates (Appendix "Toy Example" and its hyperparameters table).

* :class:`FlowActor`: velocity field v_theta(s, x_t, t) over the 2-D normalised canvas coordinate of the destination,
  2 hidden layers of 128, trained with L_Flow (:func:`flow_matching_sum_loss`). Acting (:func:`flow_destinations`): 10
  Euler steps from Gaussian noise, clip to [-1, 1]^2, project onto the closest valid destination of the state.
* :class:`Critic`: one-hot state (16) concatenated with the 2-D destination embedding, one tanh hidden layer of 48,
  a scalar output; TD loss with a' ~ pi_hat(.|s') and a Polyak target, tau = 0.02 (:func:`td_update`).

Decisions on the points the appendix leaves open (Appendix "Toy Example" of the paper):

* **Optimiser**: Adam (PyTorch defaults besides the learning rate) for both networks.
* **Actor activation and state encoding**: GELU (tanh approximation, as in the repo's FQL actors), no LayerNorm;
  the state enters the velocity network as a one-hot vector (16), concatenated with x_t (2) and t (1).
* **Initialisation**: PyTorch's default ``nn.Linear`` initialisation for both networks.
* **Ties of the projection** (two successors at the same distance from the clipped action): the lower state index.
* **Terminal next states** have no valid destination: :func:`flow_destinations` returns the state itself there; the
  TD mask removes that bootstrap term anyway.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from torch import nn

from sb3_cfp.common.flow import euler_integrate, flow_matching_loss
from sb3_cfp.common.networks import polyak_update_
from sb3_cfp.toy.mdp import CANVAS_SIDE, ToyMDP


def canvas_embedding(n_states: int, side: int = CANVAS_SIDE) -> torch.Tensor:
    """Normalised 2-D canvas coordinate of every state, ``(column, row)`` mapped onto [-1, 1]^2 (row-major canvas).

    :param n_states: number of states (``side ** 2``)
    :param side: canvas side length
    :return: (n_states, 2) float32 tensor
    """
    if n_states != side * side:
        raise ValueError(f"{n_states} states do not fill a {side}x{side} canvas")
    index = torch.arange(n_states)
    coords = torch.stack([index % side, index // side], dim=1).to(torch.float32)
    return 2.0 * coords / (side - 1) - 1.0


def one_hot(states: torch.Tensor, n_states: int) -> torch.Tensor:
    """One-hot float32 encoding of integer states.

    :param states: (B,) int64 states
    :param n_states: number of states
    :return: (B, n_states) float32
    """
    return nn.functional.one_hot(states, n_states).to(torch.float32)


class FlowActor(nn.Module):
    """Velocity field v_theta(s, x_t, t) of the flow policy (Appendix "Toy Example", "Actor hidden widths [128, 128]").

    :param n_states: number of states (size of the one-hot state input)
    :param action_dim: dimension of the destination embedding
    :param hidden_dims: hidden layer widths
    """

    def __init__(self, n_states: int, action_dim: int = 2, hidden_dims: tuple[int, ...] = (128, 128)) -> None:
        super().__init__()
        self.n_states = n_states
        self.action_dim = action_dim
        layers: list[nn.Module] = []
        in_dim = n_states + action_dim + 1
        for width in hidden_dims:
            layers += [nn.Linear(in_dim, width), nn.GELU(approximate="tanh")]
            in_dim = width
        layers.append(nn.Linear(in_dim, action_dim))
        self.net = nn.Sequential(*layers)

    def forward(self, states: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Predict the velocity.

        :param states: (B,) int64 states
        :param x_t: (B, action_dim) points on the flow path
        :param t: (B, 1) flow times in [0, 1]
        :return: (B, action_dim) velocities
        """
        return self.net(torch.cat([one_hot(states, self.n_states), x_t, t], dim=1))


class Critic(nn.Module):
    """Q_phi(s, a): one-hot state concatenated with the 2-D destination embedding, tanh hidden layer, scalar output.

    :param n_states: number of states
    :param action_dim: dimension of the destination embedding
    :param hidden_dim: width of the hidden layer ("Critic hidden width 48")
    """

    def __init__(self, n_states: int, action_dim: int = 2, hidden_dim: int = 48) -> None:
        super().__init__()
        self.n_states = n_states
        self.net = nn.Sequential(nn.Linear(n_states + action_dim, hidden_dim), nn.Tanh(), nn.Linear(hidden_dim, 1))

    def forward(self, states: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Evaluate Q.

        :param states: (B,) int64 states
        :param actions: (B, action_dim) destination embeddings
        :return: (B,) Q values
        """
        return self.net(torch.cat([one_hot(states, self.n_states), actions], dim=1)).squeeze(-1)


def flow_matching_sum_loss(
    actor: FlowActor, states: torch.Tensor, x1: torch.Tensor, x0: torch.Tensor, t: torch.Tensor
) -> torch.Tensor:
    """L_Flow as the toy example writes it: ``E ||v_theta(s, x_t, t) - (x1 - x0)||^2`` with the squared norm *summed*
    over the action dims and averaged over the batch, i.e. ``action_dim`` times the per-dim mean of
    :func:`sb3_cfp.common.flow.flow_matching_loss` (Appendix "Toy Example").

    :param actor: the velocity network
    :param states: (B,) int64 states
    :param x1: (B, 2) dataset actions (destination embeddings)
    :param x0: (B, 2) Gaussian noise
    :param t: (B, 1) flow times in [0, 1]
    :return: scalar loss
    """
    return x1.shape[1] * flow_matching_loss(actor, states, x1, noise=x0, times=t)


@torch.no_grad()
def integrate_flow(actor: FlowActor, states: torch.Tensor, noise: torch.Tensor, n_steps: int = 10) -> torch.Tensor:
    """Euler-integrate the flow from ``noise`` at t = 0 to t = 1 and clip to [-1, 1]^2 ("Flow steps 10"), without
    gradient: :func:`sb3_cfp.common.flow.euler_integrate` on the toy's velocity network.

    :param actor: the velocity network
    :param states: (B,) int64 states
    :param noise: (B, 2) Gaussian noise x0
    :param n_steps: number of Euler steps
    :return: (B, 2) clipped continuous actions
    """
    return euler_integrate(actor, states, noise, n_steps)


def project_to_valid(
    actions: torch.Tensor, states: torch.Tensor, valid: torch.Tensor, embedding: torch.Tensor
) -> torch.Tensor:
    """Closest valid destination of each state to a continuous action (Euclidean in the canvas embedding).

    :param actions: (B, 2) continuous actions
    :param states: (B,) int64 states
    :param valid: (S, S) bool validity matrix
    :param embedding: (S, 2) destination embeddings
    :return: (B,) int64 destinations; a state without successors (terminal) maps to itself
    """
    dist = torch.cdist(actions, embedding)
    dist = torch.where(valid[states], dist, torch.full_like(dist, torch.inf))
    dest = dist.argmin(dim=1)
    has_successor = valid[states].any(dim=1)
    return torch.where(has_successor, dest, states)


def flow_destinations(
    actor: FlowActor,
    states: torch.Tensor,
    noise: torch.Tensor,
    valid: torch.Tensor,
    embedding: torch.Tensor,
    n_steps: int = 10,
) -> torch.Tensor:
    """Sample pi_hat(.|s): integrate the flow from the given noise, clip, project (Appendix "Toy Example").

    :param actor: the velocity network
    :param states: (B,) int64 states
    :param noise: (B, 2) Gaussian noise
    :param valid: (S, S) bool validity matrix
    :param embedding: (S, 2) destination embeddings
    :param n_steps: number of Euler steps
    :return: (B,) int64 destinations
    """
    return project_to_valid(integrate_flow(actor, states, noise, n_steps), states, valid, embedding)


def destination_probabilities(
    actor: FlowActor,
    mdp: ToyMDP,
    n_noises: int,
    generator: torch.Generator,
    n_steps: int = 10,
) -> np.ndarray:
    """Estimate the flow policy's destination distribution of every nonterminal state by sampling noises.

    This is the [OPEN] "exact Q^{pi_hat_on}" reading: the policy matrix estimated here is evaluated exactly by
    :func:`sb3_cfp.toy.mdp.policy_evaluation`.

    :param actor: the velocity network
    :param mdp: the MDP
    :param n_noises: number of Gaussian noises per state
    :param generator: torch generator of the noises
    :param n_steps: number of Euler steps
    :return: (S, S) policy matrix (rows of terminals are zero)
    """
    nonterminal = torch.as_tensor(mdp.nonterminal_states, dtype=torch.int64)
    states = nonterminal.repeat_interleave(n_noises)
    noise = torch.randn(states.shape[0], actor.action_dim, generator=generator)
    valid = torch.as_tensor(mdp.valid)
    dest = flow_destinations(actor, states, noise, valid, canvas_embedding(mdp.n_states), n_steps)
    counts = torch.zeros(mdp.n_states, mdp.n_states, dtype=torch.float64)
    counts.index_put_((states, dest), torch.ones_like(states, dtype=torch.float64), accumulate=True)
    return (counts / n_noises).numpy()


def flow_update(
    actor: FlowActor,
    optimizer: torch.optim.Optimizer,
    states: torch.Tensor,
    x1: torch.Tensor,
    x0: torch.Tensor,
    t: torch.Tensor,
) -> float:
    """One gradient step on L_Flow.

    :param actor: the velocity network
    :param optimizer: its optimiser
    :param states: (B,) int64 states
    :param x1: (B, 2) dataset actions
    :param x0: (B, 2) Gaussian noise
    :param t: (B, 1) flow times
    :return: the loss before the step
    """
    loss = flow_matching_sum_loss(actor, states, x1, x0, t)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return float(loss.detach())


def td_update(
    critic: Critic,
    target: Critic,
    optimizer: torch.optim.Optimizer,
    batch: dict[str, torch.Tensor],
    next_action_embedding: torch.Tensor,
    gamma: float,
    tau: float,
) -> float:
    """One step on L_Q = E (Q_phi(s, a) - [r + gamma (1 - done) Q_phi_bar(s', a')])^2, then the Polyak update.

    :param critic: the online critic
    :param target: its target copy
    :param optimizer: the critic's optimiser
    :param batch: ``states`` (B,) int64, ``actions`` (B, 2) embeddings of s', ``rewards`` (B,), ``dones`` (B,),
        ``next_states`` (B,) int64
    :param next_action_embedding: (B, 2) embeddings of a' ~ pi_hat(.|s')
    :param gamma: discount factor
    :param tau: target interpolation factor
    :return: the loss before the step
    """
    with torch.no_grad():
        q_next = target(batch["next_states"], next_action_embedding)
        td_target = batch["rewards"] + gamma * (1.0 - batch["dones"]) * q_next
    loss = (critic(batch["states"], batch["actions"]) - td_target).pow(2).mean()
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    polyak_update_(list(critic.parameters()), list(target.parameters()), tau)
    return float(loss.detach())


@torch.no_grad()
def critic_matrix(critic: Critic, mdp: ToyMDP) -> np.ndarray:
    """The critic's Q on every valid edge, as an (S, S) matrix (NaN off the edges).

    :param critic: the critic
    :param mdp: the MDP
    :return: (S, S) float64 matrix
    """
    edges = torch.as_tensor(mdp.edges, dtype=torch.int64)
    q = critic(edges[:, 0], canvas_embedding(mdp.n_states)[edges[:, 1]]).double().numpy()
    out = np.full((mdp.n_states, mdp.n_states), np.nan)
    out[mdp.edges[:, 0], mdp.edges[:, 1]] = q
    return out


def clone_module(module: nn.Module) -> nn.Module:
    """Deep copy of a module with gradients off (for targets and frozen snapshots).

    :param module: the module
    :return: the copy
    """
    out = copy.deepcopy(module)
    out.requires_grad_(False)
    return out
