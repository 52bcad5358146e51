"""Flow-matching machinery: velocity field, one-step policy, Euler sampler and the BC flow loss.

Notation as in the paper's Preliminaries: ``v_theta(t, s, x_t)`` is the velocity field, ``mu_theta(s, z)`` the
output of the K-step Euler integration started at noise ``z``, ``mu_omega(s, z)`` the one-step policy.
Actions are flat vectors of ``D = h * A`` dims (a single action when ``h = 1``), time-major for chunks.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch as th
from torch import nn

from sb3_cfp.common.checks import check_count
from sb3_cfp.common.networks import build_mlp, first_layer_term, mlp_forward


class VelocityField(nn.Module):
    """The BC flow field ``v_theta(s, x_t, t)``: an MLP on ``concat(s, x_t, t)`` with the raw scalar time.

    :param obs_dim: observation features
    :param action_dim: flat (chunk) action dim D
    :param hidden_dims: hidden widths (reference: 4 x 512)
    :param layer_norm: LayerNorm in hidden layers (reference: off for actors)
    """

    def __init__(self, obs_dim: int, action_dim: int, hidden_dims: Sequence[int], layer_norm: bool = False) -> None:
        super().__init__()
        self.action_dim = action_dim
        self.net = build_mlp(obs_dim + action_dim + 1, hidden_dims, action_dim, layer_norm)
        self.precision = "fp32"  # the policy sets its precision on every network

    def obs_term(self, obs: th.Tensor) -> th.Tensor:
        """The observation's share of the first layer, to reuse over many ``(x, t)`` for the same states.

        :param obs: (..., obs_dim)
        """
        return first_layer_term(self.net, obs, self.precision)

    def forward(self, obs: th.Tensor, x: th.Tensor, t: th.Tensor, obs_term: th.Tensor | None = None) -> th.Tensor:
        """:param obs: (..., obs_dim)
        :param x: (..., D) point on the probability path
        :param t: (..., 1) time in [0, 1]
        :param obs_term: :meth:`obs_term` of ``obs`` (broadcastable), computed once by the caller
        :return: (..., D) velocities, fp32
        """
        if obs_term is None:
            return mlp_forward(self.net, th.cat([obs, x, t], dim=-1), self.precision)
        return mlp_forward(self.net, th.cat([x, t], dim=-1), self.precision, first_term=obs_term)


class OneStepPolicy(nn.Module):
    """The one-step noise-conditioned policy ``mu_omega(s, z)`` of FQL/QCFQL (unsquashed output).

    :param obs_dim: observation features
    :param action_dim: flat (chunk) action dim D
    :param hidden_dims: hidden widths
    :param layer_norm: LayerNorm in hidden layers (reference: off)
    """

    def __init__(self, obs_dim: int, action_dim: int, hidden_dims: Sequence[int], layer_norm: bool = False) -> None:
        super().__init__()
        self.action_dim = action_dim
        self.net = build_mlp(obs_dim + action_dim, hidden_dims, action_dim, layer_norm)
        self.precision = "fp32"

    def forward(self, obs: th.Tensor, z: th.Tensor) -> th.Tensor:
        return mlp_forward(self.net, th.cat([obs, z], dim=-1), self.precision)


def euler_times(num_steps: int) -> list[float]:
    """The Euler time grid ``t_i = i / K`` for ``i = 0..K-1`` (t never reaches 1).

    :param num_steps: K
    """
    num_steps = check_count("flow_steps", num_steps, 1)
    return [i / num_steps for i in range(num_steps)]


def euler_integrate(
    velocity_field: nn.Module,
    obs: th.Tensor,
    noise: th.Tensor,
    num_steps: int,
    clip: bool = True,
    obs_term: th.Tensor | None = None,
) -> th.Tensor:
    """``mu_theta(s, z)``: integrate ``dx/dt = v(s, x, t)`` from ``x_0 = z`` with K Euler steps.

    No clipping between steps; the result is clipped to [-1, 1] at the end when ``clip``. Gradients flow through
    every step unless the caller runs this under ``torch.no_grad()`` (QCFQL-nstep backpropagates through it, the
    QCFQL-nstep actor loss; distillation targets and samples do not). A :class:`VelocityField` computes the
    observation's share of its first layer once for all K steps.

    :param velocity_field: ``v(obs, x, t)``
    :param obs: (..., obs_dim); (B, obs_dim) with noise (B, N, D) scores N samples per state
    :param noise: (..., D) starting noise z
    :param num_steps: K
    :param clip: clip the final point to [-1, 1]
    :param obs_term: ``velocity_field.obs_term(obs)``, if the caller already has it
    """
    x = noise
    dt = 1.0 / num_steps
    if obs_term is None and isinstance(velocity_field, VelocityField):
        obs_term = velocity_field.obs_term(obs)
    shared: dict[str, th.Tensor] = {}
    if obs_term is not None:
        while obs_term.dim() < noise.dim():  # (B, W) over (B, N, D) noise: broadcast over the samples
            obs_term = obs_term.unsqueeze(-2)
        shared["obs_term"] = obs_term
    for t in euler_times(num_steps):
        t_col = th.full((*x.shape[:-1], 1), t, dtype=x.dtype, device=x.device)
        x = x + dt * velocity_field(obs, x, t_col, **shared)
    return x.clamp(-1.0, 1.0) if clip else x


def flow_matching_loss(
    velocity_field: nn.Module,
    obs: th.Tensor,
    actions: th.Tensor,
    valid: th.Tensor | None = None,
    noise: th.Tensor | None = None,
    times: th.Tensor | None = None,
    obs_term: th.Tensor | None = None,
) -> th.Tensor:
    """L_Flow(theta) of the Preliminaries: ``E ||v_theta(t, s, x_t) - (x_1 - x_0)||^2`` on the linear path.

    ``x_t = (1 - t) x_0 + t x_1`` with ``x_0 ~ N(0, I)`` and one ``t ~ U[0, 1)`` per sample. The squared error is
    a plain mean over batch and dims (no 1/2, no sum over dims). With chunks, ``valid`` (B, h) masks the error per
    chunk step and the mean still divides by ``B * h * A`` (the reference convention,
    ``ColinQiyangLi/qc@agents/acfql.py``).

    :param velocity_field: ``v(obs, x, t)``
    :param obs: (B, obs_dim)
    :param actions: (B, D) dataset (chunk) actions x_1, ``D = h * A``
    :param valid: optional (B, h) per-step validity mask
    :param noise: optional x_0 (B, D); drawn when None
    :param times: optional t (B, 1); drawn when None
    :param obs_term: ``velocity_field.obs_term(obs)``, to share it with an Euler integration of the same states
    """
    x1 = actions
    x0 = th.randn_like(x1) if noise is None else noise
    t = th.rand((x1.shape[0], 1), dtype=x1.dtype, device=x1.device) if times is None else times
    x_t = (1.0 - t) * x0 + t * x1
    velocity = velocity_field(obs, x_t, t) if obs_term is None else velocity_field(obs, x_t, t, obs_term=obs_term)
    err = (velocity - (x1 - x0)).pow(2)
    if valid is not None:
        horizon = valid.shape[1]
        err = err.reshape(err.shape[0], horizon, -1) * valid.unsqueeze(-1)
    return err.mean()
