"""The loss pieces every flow algorithm shares, as pure functions of tensors, networks and a little configuration.

An algorithm file (``fql/fql.py``, ``qc/qc.py``, ``qcfql_nstep/qcfql_nstep.py``) writes its actor objective with
these pieces and the flow maths of :mod:`sb3_cfp.common.flow`; :meth:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm.
_losses` adds the critic's TD loss when the phase trains the critic. Equation numbers are those of the CFP paper
(Preliminaries and the Implementation appendix):

- :func:`td_loss`: the h-step TD loss of every critic (eq. 10 for FQL, eq. 12 for QCFQL and QCFQL-nstep, eq. 18
  for QC); the algorithms differ only by the TD-target action ``a'``, which is their policy's ``sample_chunks``;
- :func:`q_term`: the actor's Q-term ``E[-Q_phi(s, a)]``, the second term of eqs. 9, 11 and 14;
- :func:`total_loss`: the sum that one backward pass differentiates;
- :func:`draw_noise`: every random draw of an update, made before the losses, so that they hold no RNG and compile;
- :func:`gradient_norm`, :class:`DivergenceError` and :func:`divergence_error`: the divergence guard;
- :func:`compiled_or_none`: the loud fallback from the compiled update (:mod:`sb3_cfp.common.compiled_update`) to
  the eager one.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable
from typing import NamedTuple, TypeVar

import torch as th

from sb3_cfp.common.buffers import ChunkSamples
from sb3_cfp.common.checks import user_stacklevel
from sb3_cfp.common.networks import CriticEnsemble, aggregate_q
from sb3_cfp.common.policies import FlowPolicy

Result = TypeVar("Result")


class StepNoise(NamedTuple):
    """Every random draw of one update, made before the losses (so the loss function holds no RNG and compiles).

    :param target: the TD-target policy noise at ``s_{t+h}`` (``policy.target_noise``); None without a critic
    :param x0: the start of the BC flow path (B, D)
    :param t: the BC flow time (B, 1)
    :param z: the actor's sample noise (B, D): the one-step policy's, or the Euler start of the Q-loss
    """

    target: th.Tensor | None
    x0: th.Tensor
    t: th.Tensor
    z: th.Tensor


class DivergenceError(RuntimeError):
    """Training produced a non-finite loss or gradient; the update was not applied."""


def draw_noise(policy: FlowPolicy, batch_size: int, critic: bool) -> StepNoise:
    """The random draws of one update, in a fixed order: TD target, flow path start, flow time, actor noise.

    :param policy: the policy (its chunk size D, its TD-target noise and its device)
    :param batch_size: B
    :param critic: the update trains the critic (draws the TD-target noise)
    """
    dim, device = policy.chunk_dim, policy.device
    target = policy.target_noise(batch_size) if critic else None
    x0 = th.randn((batch_size, dim), device=device)
    t = th.rand((batch_size, 1), device=device)
    return StepNoise(target, x0, t, th.randn((batch_size, dim), device=device))


def td_loss(
    policy: FlowPolicy,
    batch: ChunkSamples,
    discount: float,
    q_agg: str,
    target_noise: th.Tensor | None = None,
) -> tuple[th.Tensor, dict[str, th.Tensor]]:
    """The h-step TD loss of every critic (eqs. 10, 12 and 18).

    ``y = R + discount * mask * agg_E Q_target(s_{t+h}, a')`` (no gradient) with ``R = sum_{j<h} gamma^j r_{t+j}``,
    ``discount = gamma^h`` and ``a' = policy.sample_chunks(s_{t+h})`` (for QC the best of N, chosen by the online
    critic); ``L = mean_{E,B} valid_last * (Q_e(s_t, a_t) - y)^2``: samples whose chunk crosses an episode end before
    its last step get weight 0, and the mean still divides by E * B, as the references.

    :param policy: the policy: its critic, target critic and TD-target action
    :param batch: the minibatch
    :param discount: ``gamma ** h``
    :param q_agg: ensemble aggregation of the target values ('mean' or 'min')
    :param target_noise: the noise of ``a'`` (:attr:`StepNoise.target`); None draws it here
    :return: the loss and its logged terms (``critic_loss``, ``q_mean``, ``target_mean``)
    """
    with th.no_grad():
        next_actions = policy.sample_chunks(batch.next_observations, noise=target_noise)
        target_q = aggregate_q(policy.critic_target(batch.next_observations, next_actions), q_agg)
        target = batch.rewards + discount * batch.masks * target_q
    q = policy.critic(batch.observations, batch.actions.flatten(1))
    loss = ((q - target.unsqueeze(0)).pow(2) * batch.valid[:, -1]).mean()
    return loss, {"critic_loss": loss.detach(), "q_mean": q.detach().mean(), "target_mean": target.mean()}


def q_term(
    critic: CriticEnsemble, obs: th.Tensor, actions: th.Tensor, normalize: bool = False
) -> tuple[th.Tensor, dict[str, th.Tensor]]:
    """The actor's Q-term ``E[-Q_phi(s, a)]`` with ``a`` from the actor (the second term of eqs. 9, 11 and 14).

    The ensemble mean, with the critic's parameters detached: the gradient reaches the actor through ``a`` only.

    :param critic: the online critic ensemble
    :param obs: (B, obs_dim)
    :param actions: (B, h * A) actions of the actor, with gradient
    :param normalize: divide by ``stopgrad(mean |Q|)`` (FQL's ``normalize_q_loss`` option)
    :return: the term and its logged values (``q_loss``, ``q_pi``)
    """
    q = critic(obs, actions, detach_params=True).mean(dim=0)
    loss = -q.mean()
    if normalize:
        loss = loss / q.abs().mean().detach().clamp_min(1e-6)
    return loss, {"q_loss": loss.detach(), "q_pi": q.detach().mean()}


def total_loss(
    actor_loss: th.Tensor,
    actor_info: dict[str, th.Tensor],
    critic: tuple[th.Tensor, dict[str, th.Tensor]] | None = None,
) -> tuple[th.Tensor, dict[str, th.Tensor]]:
    """The loss of one update -- the actor's objective, plus the TD loss when the critic trains -- and its terms.

    :param actor_loss: the actor's objective
    :param actor_info: its logged terms
    :param critic: the TD loss and its logged terms (:func:`td_loss`), or None when the critic does not train
    """
    info = {**actor_info, "actor_loss": actor_loss.detach()}
    if critic is None:
        return actor_loss, info
    critic_loss, critic_info = critic
    # the terms are summed directly: Inductor (torch 2.13, CPU) drops the gradient of a zero accumulator
    return critic_loss + actor_loss, {**critic_info, **info}


def gradient_norm(parameters: Iterable[th.nn.Parameter]) -> th.Tensor:
    """The global L2 norm of the parameters' gradients (0 when none has one).

    :param parameters: the parameters that were differentiated
    """
    grads = [p.grad for p in parameters if p.grad is not None]
    return th.linalg.vector_norm(th.stack(th._foreach_norm(grads))) if grads else th.zeros(())


def divergence_error(
    owner: str, where: str, info: dict[str, th.Tensor], grad_norm: float | None, checkpoint: str | None
) -> DivergenceError:
    """The :class:`DivergenceError` of an update that was refused, naming its non-finite terms.

    :param owner: the algorithm's class name
    :param where: which update, e.g. ``"offline update 4 (update 4 overall)"``
    :param info: the update's logged loss terms (the non-finite ones are named)
    :param grad_norm: the gradient norm, if known
    :param checkpoint: the last checkpoint saved, if any
    """
    bad = [key for key, value in info.items() if not bool(th.isfinite(value).all())]
    terms = ", ".join(bad) if bad else "the gradient" + ("" if grad_norm is None else f" (norm {grad_norm})")
    saved = checkpoint or "none saved (add sb3_cfp.common.callbacks.Checkpoint to keep one)"
    return DivergenceError(
        f"{owner}: non-finite {terms} in the {where}; the update was not applied. Last good checkpoint: {saved}"
    )


def compiled_or_none(update: Callable[[], Result], owner: str) -> Result | None:
    """Run the compiled update; if compiling or running the graph fails, warn loudly and return None.

    The caller then makes the update eagerly and stops compiling. A :class:`DivergenceError` is not a compiler
    failure: it propagates.

    :param update: the compiled update (its first call compiles)
    :param owner: the algorithm's class name, for the warning
    """
    try:
        return update()
    except DivergenceError:
        raise
    except Exception as exc:  # noqa: BLE001  (any compiler failure: fall back, loudly)
        warnings.warn(
            f"{owner}: torch.compile of the update failed ({type(exc).__name__}: {exc}); "
            "training goes on eagerly (compile_update=False)",
            stacklevel=user_stacklevel(),
        )
        return None
