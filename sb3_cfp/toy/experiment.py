"""The toy example's pipeline, O2O versus CFP, and its JSON record.

Appendix "Toy Example" of the paper, and its figure "Critic calibration in the toy MDP".

Per seed (:func:`run_seed`), following the appendix's "Implementation" steps:

1. sample D_off, D_actor and D_replay (35,000 episodes each) and fit one flow on D_off: pi_hat_off;
2. initialise a critic once and save its random parameters phi_init;
3. train that critic for 500 TD updates on D_off with pi_hat_off in the TD target: phi_off;
4. starting from pi_hat_off, 500 more flow updates on D_actor; freeze the result: pi_hat_on;
5. draw one common sequence of replay minibatch indices and one common sequence of Gaussian policy noises
   (:class:`MinibatchStream`);
6. run O2O from phi_off and CFP from phi_init, 500 TD updates each on D_replay with the frozen pi_hat_on, both
   reading the same stream (:func:`run_td_phase`). The arms differ only in the critic's starting parameters: each
   gets a fresh Adam and a target network copied from its own starting parameters.

Metric: RMSE between the critic and the exact Q^{pi_hat_on} over all valid edges, at update 0 and every 10 updates.
Q^{pi_hat_on} (and Q^{pi_hat_off}) are exact policy evaluations (:func:`sb3_cfp.toy.mdp.policy_evaluation`) of the
flow's destination probabilities, estimated from ``n_policy_noises`` noises per state.

Decisions on the points the appendix leaves open (Appendix "Toy Example" of the paper), besides those recorded in
:mod:`sb3_cfp.toy.mdp` and :mod:`sb3_cfp.toy.networks`:

* **Flow updates for pi_hat_off**: ``offline_flow_updates`` (default 500, the table's "Offline updates 500" read as
  applying to the actor as well as the critic). The actor-shift updates (step 4) continue with the same Adam state.
* **"Near-optimal" policy of D_replay**: the same eps-greedy policy w.r.t. Q* that generates D_actor.
* **Seeds**: one seed drives everything of a run (datasets, network initialisations, minibatches, noises).
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from sb3_cfp.toy.mdp import (
    PAPER_MDP,
    ToyMDP,
    Transitions,
    edge_triples,
    edge_values,
    epsilon_greedy_policy,
    mixture_policy,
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
    clone_module,
    critic_matrix,
    destination_probabilities,
    flow_destinations,
    flow_update,
    td_update,
)

Progress = Callable[[str], None]
StateDict = dict[str, torch.Tensor]


@dataclasses.dataclass(frozen=True)
class ToyConfig:
    """Settings of the toy example; the defaults are the table "Hyperparameters of the toy example" (plus the
    [OPEN] choices).

    :param batch_size: minibatch size of every update
    :param offline_episodes: episodes of D_off
    :param actor_episodes: episodes of D_actor
    :param replay_episodes: episodes of D_replay
    :param max_episode_length: cap on the transitions of an episode
    :param offline_greed: mass of the offline policy on the successors closest to state 0
    :param online_epsilon: epsilon of the eps-greedy (w.r.t. Q*) online policy
    :param uniform_replay_mixture: weight of pi_uniform in pi_replay
    :param flow_steps: Euler steps of the flow at inference
    :param actor_hidden_dims: hidden widths of the velocity network
    :param actor_lr: Adam learning rate of the actor
    :param critic_hidden_dim: hidden width of the critic
    :param critic_lr: Adam learning rate of the critic
    :param offline_flow_updates: flow updates on D_off giving pi_hat_off ([OPEN])
    :param offline_critic_updates: TD updates on D_off giving phi_off
    :param actor_shift_updates: flow updates on D_actor giving pi_hat_on
    :param online_updates: TD updates of each online arm
    :param tau: target network interpolation factor
    :param record_every: RMSE recording interval (in updates)
    :param n_policy_noises: noises per state used to estimate the flow's destination probabilities
    """

    batch_size: int = 256
    offline_episodes: int = 35_000
    actor_episodes: int = 35_000
    replay_episodes: int = 35_000
    max_episode_length: int = 80
    offline_greed: float = 0.985
    online_epsilon: float = 0.05
    uniform_replay_mixture: float = 0.30
    flow_steps: int = 10
    actor_hidden_dims: tuple[int, ...] = (128, 128)
    actor_lr: float = 3e-4
    critic_hidden_dim: int = 48
    critic_lr: float = 1e-3
    offline_flow_updates: int = 500
    offline_critic_updates: int = 500
    actor_shift_updates: int = 500
    online_updates: int = 500
    tau: float = 0.02
    record_every: int = 10
    n_policy_noises: int = 4096


#: A reduced setting for tests and ``--quick`` (same pipeline, fewer episodes and updates).
QUICK_CONFIG = ToyConfig(
    offline_episodes=2_000,
    actor_episodes=2_000,
    replay_episodes=2_000,
    offline_flow_updates=60,
    offline_critic_updates=40,
    actor_shift_updates=60,
    online_updates=40,
    n_policy_noises=256,
)


@dataclasses.dataclass(frozen=True)
class TensorData:
    """A :class:`~sb3_cfp.toy.mdp.Transitions` dataset as torch tensors.

    :param states: (N,) int64 s
    :param next_states: (N,) int64 s' (= the action)
    :param actions: (N, 2) float32 canvas embedding of s'
    :param rewards: (N,) float32
    :param dones: (N,) float32 TD mask (terminal or truncated)
    """

    states: torch.Tensor
    next_states: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    dones: torch.Tensor

    @classmethod
    def from_transitions(cls, data: Transitions, embedding: torch.Tensor) -> TensorData:
        """Convert a numpy dataset.

        :param data: the transitions
        :param embedding: (S, 2) destination embeddings
        :return: the tensor dataset
        """
        next_states = torch.as_tensor(data.next_states, dtype=torch.int64)
        return cls(
            states=torch.as_tensor(data.states, dtype=torch.int64),
            next_states=next_states,
            actions=embedding[next_states],
            rewards=torch.as_tensor(data.rewards, dtype=torch.float32),
            dones=torch.as_tensor(data.dones, dtype=torch.float32),
        )

    def __len__(self) -> int:
        return int(self.states.shape[0])

    def batch(self, indices: np.ndarray) -> dict[str, torch.Tensor]:
        """Gather a minibatch.

        :param indices: (B,) row indices
        :return: the fields of those rows, keyed as :func:`sb3_cfp.toy.networks.td_update` expects
        """
        idx = torch.as_tensor(indices, dtype=torch.int64)
        return {
            "states": self.states[idx],
            "next_states": self.next_states[idx],
            "actions": self.actions[idx],
            "rewards": self.rewards[idx],
            "dones": self.dones[idx],
        }


@dataclasses.dataclass(frozen=True)
class MinibatchStream:
    """A pre-drawn sequence of minibatch indices and policy noises, consumed one row per update (step 5).

    :param indices: (U, B) int64 dataset rows of each update
    :param noises: (U, B, 2) float32 Gaussian noises of a' ~ pi_hat(.|s') of each update
    """

    indices: np.ndarray
    noises: torch.Tensor

    def __len__(self) -> int:
        return int(self.indices.shape[0])


def draw_stream(
    n_data: int, n_updates: int, batch_size: int, rng: np.random.Generator, generator: torch.Generator
) -> MinibatchStream:
    """Draw ``n_updates`` minibatches (uniform with replacement) and the matching policy noises.

    :param n_data: dataset size
    :param n_updates: number of updates
    :param batch_size: minibatch size
    :param rng: numpy generator of the indices
    :param generator: torch generator of the noises
    :return: the stream
    """
    indices = rng.integers(0, n_data, size=(n_updates, batch_size), dtype=np.int64)
    noises = torch.randn(n_updates, batch_size, 2, generator=generator)
    return MinibatchStream(indices=indices, noises=noises)


def params_digest(params: StateDict) -> str:
    """SHA-256 of a state dict's tensors (names and values), to tell parameter sets apart in records and tests.

    :param params: the state dict
    :return: hex digest
    """
    h = hashlib.sha256()
    for name, tensor in params.items():
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def consumption_digest(indices: np.ndarray, noise: torch.Tensor, next_actions: torch.Tensor) -> str:
    """SHA-256 of what one TD update consumed: minibatch indices, policy noise and the sampled a'.

    :param indices: (B,) minibatch rows
    :param noise: (B, 2) policy noise
    :param next_actions: (B,) sampled destinations a'
    :return: hex digest
    """
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(indices).tobytes())
    h.update(noise.contiguous().numpy().tobytes())
    h.update(next_actions.contiguous().numpy().tobytes())
    return h.hexdigest()


def rmse(q: np.ndarray, reference: np.ndarray) -> float:
    """Root mean squared error over edge vectors.

    :param q: (E,) values
    :param reference: (E,) reference values
    :return: the RMSE
    """
    return float(np.sqrt(np.mean((q - reference) ** 2)))


@dataclasses.dataclass
class TDPhaseResult:
    """Record of one TD phase (offline critic, or one online arm).

    :param steps: updates at which the critic was evaluated (0, record_every, ...)
    :param rmse: per reference name, the RMSE to it at each recorded step
    :param start_digest: :func:`params_digest` of the starting critic parameters
    :param consumed: :func:`consumption_digest` of every update, in order
    :param params: final critic parameters
    :param q: final critic Q matrix (NaN off the edges)
    """

    steps: list[int]
    rmse: dict[str, list[float]]
    start_digest: str
    consumed: list[str]
    params: StateDict
    q: np.ndarray


def run_td_phase(
    mdp: ToyMDP,
    config: ToyConfig,
    start_params: StateDict,
    data: TensorData,
    actor: FlowActor,
    stream: MinibatchStream,
    references: dict[str, np.ndarray],
) -> TDPhaseResult:
    """Run TD updates from ``start_params``: fresh Adam, target copied from the start, a' from the frozen ``actor``.

    :param mdp: the MDP
    :param config: the settings
    :param start_params: starting critic parameters (not modified)
    :param data: the dataset the minibatch indices refer to
    :param actor: the policy of the TD target (not trained here)
    :param stream: minibatch indices and policy noises, one row per update
    :param references: reference Q matrices to report the RMSE to, by name
    :return: the phase record
    """
    critic = Critic(mdp.n_states, hidden_dim=config.critic_hidden_dim)
    critic.load_state_dict(start_params)
    target = clone_module(critic)
    optimizer = torch.optim.Adam(critic.parameters(), lr=config.critic_lr)
    valid = torch.as_tensor(mdp.valid)
    embedding = canvas_embedding(mdp.n_states)
    reference_edges = {name: edge_values(mdp, q) for name, q in references.items()}
    steps: list[int] = []
    curves: dict[str, list[float]] = {name: [] for name in references}

    def record(step: int) -> None:
        q_edges = edge_values(mdp, critic_matrix(critic, mdp))
        steps.append(step)
        for name, ref in reference_edges.items():
            curves[name].append(rmse(q_edges, ref))

    consumed: list[str] = []
    record(0)
    for update in range(len(stream)):
        indices, noise = stream.indices[update], stream.noises[update]
        batch = data.batch(indices)
        next_actions = flow_destinations(actor, batch["next_states"], noise, valid, embedding, config.flow_steps)
        consumed.append(consumption_digest(indices, noise, next_actions))
        td_update(critic, target, optimizer, batch, embedding[next_actions], mdp.gamma, config.tau)
        if (update + 1) % config.record_every == 0:
            record(update + 1)
    params = {name: tensor.detach().clone() for name, tensor in critic.state_dict().items()}
    return TDPhaseResult(
        steps=steps,
        rmse=curves,
        start_digest=params_digest(start_params),
        consumed=consumed,
        params=params,
        q=critic_matrix(critic, mdp),
    )


def train_flow(
    actor: FlowActor,
    optimizer: torch.optim.Optimizer,
    data: TensorData,
    n_updates: int,
    batch_size: int,
    rng: np.random.Generator,
    generator: torch.Generator,
) -> list[float]:
    """Flow-matching updates on a dataset (minibatches uniform with replacement, x0 ~ N(0, I), t ~ U[0, 1]).

    :param actor: the velocity network, trained in place
    :param optimizer: its optimiser
    :param data: the dataset (its ``actions`` are the targets x1)
    :param n_updates: number of updates
    :param batch_size: minibatch size
    :param rng: numpy generator of the minibatch indices
    :param generator: torch generator of x0 and t
    :return: the loss of every update
    """
    losses = []
    for _ in range(n_updates):
        idx = torch.as_tensor(rng.integers(0, len(data), size=batch_size), dtype=torch.int64)
        x0 = torch.randn(batch_size, actor.action_dim, generator=generator)
        t = torch.rand(batch_size, 1, generator=generator)
        losses.append(flow_update(actor, optimizer, data.states[idx], data.actions[idx], x0, t))
    return losses


@dataclasses.dataclass
class SeedResult:
    """Everything one seed of the pipeline produces.

    :param seed: the seed
    :param q_star: exact Q* (S, S)
    :param q_pi_off: exact Q^{pi_hat_off} (S, S)
    :param q_pi_on: exact Q^{pi_hat_on} (S, S)
    :param pi_hat_off: destination probabilities of pi_hat_off (S, S)
    :param pi_hat_on: destination probabilities of pi_hat_on (S, S)
    :param offline: the offline critic phase (phi_init -> phi_off, RMSE to Q^{pi_hat_off})
    :param o2o: the online arm started from phi_off
    :param cfp: the online arm started from phi_init
    :param init_digest: :func:`params_digest` of phi_init
    :param dataset_sizes: number of transitions of each dataset
    :param seconds: wall time of the seed
    """

    seed: int
    q_star: np.ndarray
    q_pi_off: np.ndarray
    q_pi_on: np.ndarray
    pi_hat_off: np.ndarray
    pi_hat_on: np.ndarray
    offline: TDPhaseResult
    o2o: TDPhaseResult
    cfp: TDPhaseResult
    init_digest: str
    dataset_sizes: dict[str, int]
    seconds: float


def _silent(_: str) -> None:
    """Default progress sink."""


def run_seed(config: ToyConfig, seed: int, mdp: ToyMDP = PAPER_MDP, progress: Progress = _silent) -> SeedResult:
    """Run the whole pipeline of Appendix "Toy Example" for one seed.

    :param config: the settings
    :param seed: seeds numpy (datasets, minibatches) and torch (initialisations, noises)
    :param mdp: the MDP
    :param progress: receives one line per stage
    :return: the seed's record
    """
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    generator = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    embedding = canvas_embedding(mdp.n_states)

    q_star = value_iteration(mdp)
    pi_actor = epsilon_greedy_policy(mdp, q_star, config.online_epsilon)
    policies = {
        "offline": offline_policy(mdp, config.offline_greed),
        "actor": pi_actor,
        "replay": mixture_policy(pi_actor, uniform_policy(mdp), config.uniform_replay_mixture),
    }
    episodes = {
        "offline": config.offline_episodes,
        "actor": config.actor_episodes,
        "replay": config.replay_episodes,
    }
    datasets = {
        name: TensorData.from_transitions(
            sample_episodes(mdp, policy, episodes[name], config.max_episode_length, rng), embedding
        )
        for name, policy in policies.items()
    }
    sizes = {name: len(data) for name, data in datasets.items()}
    progress(f"seed {seed}: datasets " + ", ".join(f"{k}={v}" for k, v in sizes.items()) + " transitions")

    # Step 1: pi_hat_off.
    actor = FlowActor(mdp.n_states, hidden_dims=config.actor_hidden_dims)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=config.actor_lr)
    losses = train_flow(
        actor, actor_optimizer, datasets["offline"], config.offline_flow_updates, config.batch_size, rng, generator
    )
    pi_off_actor = clone_module(actor)
    progress(f"seed {seed}: pi_hat_off fitted ({config.offline_flow_updates} flow updates, loss {losses[-1]:.3f})")

    pi_hat_off = destination_probabilities(pi_off_actor, mdp, config.n_policy_noises, generator, config.flow_steps)
    q_pi_off = policy_evaluation(mdp, pi_hat_off)

    # Step 2: phi_init.
    critic = Critic(mdp.n_states, hidden_dim=config.critic_hidden_dim)
    phi_init = {name: tensor.detach().clone() for name, tensor in critic.state_dict().items()}

    # Step 3: phi_off.
    offline_stream = draw_stream(
        len(datasets["offline"]), config.offline_critic_updates, config.batch_size, rng, generator
    )
    offline = run_td_phase(
        mdp, config, phi_init, datasets["offline"], pi_off_actor, offline_stream, {"q_pi_off": q_pi_off}
    )
    progress(f"seed {seed}: phi_off trained, RMSE to Q^pi_off {offline.rmse['q_pi_off'][-1]:.3f}")

    # Step 4: pi_hat_on, continuing from pi_hat_off (same Adam state).
    losses = train_flow(
        actor, actor_optimizer, datasets["actor"], config.actor_shift_updates, config.batch_size, rng, generator
    )
    pi_on_actor = clone_module(actor)
    pi_hat_on = destination_probabilities(pi_on_actor, mdp, config.n_policy_noises, generator, config.flow_steps)
    q_pi_on = policy_evaluation(mdp, pi_hat_on)
    progress(f"seed {seed}: pi_hat_on frozen ({config.actor_shift_updates} flow updates, loss {losses[-1]:.3f})")
    references = {"q_pi_on": q_pi_on, "q_pi_off": q_pi_off}

    # Steps 5-6: one common stream, two arms that differ only in the starting critic parameters.
    online_stream = draw_stream(len(datasets["replay"]), config.online_updates, config.batch_size, rng, generator)
    arms = {}
    for name, start_params in (("o2o", offline.params), ("cfp", phi_init)):
        arms[name] = run_td_phase(mdp, config, start_params, datasets["replay"], pi_on_actor, online_stream, references)
        progress(
            f"seed {seed}: {name.upper()} RMSE to Q^pi_on {arms[name].rmse['q_pi_on'][0]:.3f} -> "
            f"{arms[name].rmse['q_pi_on'][-1]:.3f}"
        )
    return SeedResult(
        seed=seed,
        q_star=q_star,
        q_pi_off=q_pi_off,
        q_pi_on=q_pi_on,
        pi_hat_off=pi_hat_off,
        pi_hat_on=pi_hat_on,
        offline=offline,
        o2o=arms["o2o"],
        cfp=arms["cfp"],
        init_digest=params_digest(phi_init),
        dataset_sizes=sizes,
        seconds=time.perf_counter() - start,
    )


def summarize(o2o: np.ndarray, cfp: np.ndarray) -> dict[str, Any]:
    """Compare the RMSE curves of the two arms.

    :param o2o: (n_seeds, n_steps) RMSE of O2O to Q^{pi_hat_on}
    :param cfp: (n_seeds, n_steps) RMSE of CFP to Q^{pi_hat_on}
    :return: final and mean RMSE (mean and std over seeds) and whether CFP stays below O2O at every recorded step
    """
    out: dict[str, Any] = {}
    for name, curves in (("o2o", o2o), ("cfp", cfp)):
        final, mean = curves[:, -1], curves.mean(axis=1)
        out[name] = {
            "final_rmse_mean": float(final.mean()),
            "final_rmse_std": float(final.std(ddof=1)) if len(final) > 1 else 0.0,
            "mean_rmse_mean": float(mean.mean()),
            "mean_rmse_std": float(mean.std(ddof=1)) if len(mean) > 1 else 0.0,
        }
    below = cfp < o2o
    out["cfp_below_o2o_every_step_seed_mean"] = bool(np.all(cfp.mean(axis=0) < o2o.mean(axis=0)))
    out["cfp_below_o2o_every_step_every_seed"] = bool(np.all(below))
    out["fraction_of_steps_cfp_below_o2o"] = float(below.mean())
    return out


def _phase_record(phase: TDPhaseResult) -> dict[str, Any]:
    """JSON view of a TD phase (digests combined into one)."""
    return {
        "steps": phase.steps,
        "rmse": phase.rmse,
        "start_params_sha256": phase.start_digest,
        "consumed_sha256": hashlib.sha256("".join(phase.consumed).encode()).hexdigest(),
    }


def results_to_json(
    config: ToyConfig, results: list[SeedResult], seconds: float, mdp: ToyMDP = PAPER_MDP
) -> dict[str, Any]:
    """Build the experiment's JSON record.

    Top-level ``q_pi_off`` and ``q_pi_on`` are those of the first seed (the one of the heatmaps); every seed's own
    targets and final critics are under ``runs``.

    :param config: the settings
    :param results: one record per seed
    :param seconds: total wall time
    :param mdp: the MDP
    :return: a JSON-serialisable dict
    """
    o2o = np.array([r.o2o.rmse["q_pi_on"] for r in results])
    cfp = np.array([r.cfp.rmse["q_pi_on"] for r in results])
    first = results[0]
    return {
        "settings": {
            **dataclasses.asdict(config),
            "gamma": mdp.gamma,
            "seeds": [r.seed for r in results],
            "torch": torch.__version__,
            "numpy": np.__version__,
            "torch_threads": torch.get_num_threads(),
            "machine": platform.platform(),
        },
        "edges": [[int(s), int(s_next)] for s, s_next in mdp.edges],
        "q_star": edge_triples(mdp, first.q_star),
        "q_pi_off": edge_triples(mdp, first.q_pi_off),
        "q_pi_on": edge_triples(mdp, first.q_pi_on),
        "steps": first.o2o.steps,
        "rmse": {"o2o": o2o.tolist(), "cfp": cfp.tolist()},
        "rmse_to_q_pi_off": {
            "o2o": [r.o2o.rmse["q_pi_off"] for r in results],
            "cfp": [r.cfp.rmse["q_pi_off"] for r in results],
        },
        "summary": summarize(o2o, cfp),
        "wall_time_s": seconds,
        "runs": [
            {
                "seed": r.seed,
                "seconds": r.seconds,
                "dataset_sizes": r.dataset_sizes,
                "phi_init_sha256": r.init_digest,
                "q_pi_off": edge_triples(mdp, r.q_pi_off),
                "q_pi_on": edge_triples(mdp, r.q_pi_on),
                "pi_hat_off": edge_triples(mdp, r.pi_hat_off),
                "pi_hat_on": edge_triples(mdp, r.pi_hat_on),
                "q_offline_critic": edge_triples(mdp, r.offline.q),
                "q_o2o": edge_triples(mdp, r.o2o.q),
                "q_cfp": edge_triples(mdp, r.cfp.q),
                "offline": _phase_record(r.offline),
                "o2o": _phase_record(r.o2o),
                "cfp": _phase_record(r.cfp),
            }
            for r in results
        ],
    }


def format_summary(summary: dict[str, Any], seconds: float) -> str:
    """Human-readable lines of :func:`summarize` (printed by the CLI).

    :param summary: output of :func:`summarize`
    :param seconds: total wall time
    :return: the text
    """
    lines = []
    for name in ("o2o", "cfp"):
        s = summary[name]
        lines.append(
            f"{name.upper():>3}: final RMSE {s['final_rmse_mean']:.3f} +- {s['final_rmse_std']:.3f}, "
            f"mean RMSE over steps {s['mean_rmse_mean']:.3f} +- {s['mean_rmse_std']:.3f} (mean +- std over seeds)"
        )
    lines.append(
        f"CFP below O2O at every recorded step: seed-mean curve {summary['cfp_below_o2o_every_step_seed_mean']}, "
        f"every seed {summary['cfp_below_o2o_every_step_every_seed']} "
        f"({100 * summary['fraction_of_steps_cfp_below_o2o']:.1f}% of seed-steps)"
    )
    lines.append(f"wall time {seconds:.1f} s ({math.floor(seconds / 60)} min {seconds % 60:.0f} s)")
    return "\n".join(lines)
