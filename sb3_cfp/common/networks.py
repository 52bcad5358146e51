"""MLPs and the batched critic ensemble, with the initialisation of the JAX references.

Reference semantics (``seohongpark/fql@utils/networks.py``): each hidden layer is Dense -> GELU (tanh
approximation) -> LayerNorm (eps 1e-6, critics only); the output layer has neither; every weight is Xavier-uniform
(gain 1), every bias zero.
PyTorch's defaults (exact GELU, LN eps 1e-5, Kaiming-uniform init) all differ and are overridden here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch as th
from torch import nn
from torch.nn import functional as F

from sb3_cfp.common.checks import check_q_agg
from sb3_cfp.common.precision import cast, compute_dtype, gelu_tanh

LAYER_NORM_EPS = 1e-6


def init_linear_(layer: nn.Linear) -> None:
    """Xavier-uniform weights and zero bias, in place (flax ``variance_scaling(1, 'fan_avg', 'uniform')``)."""
    nn.init.xavier_uniform_(layer.weight)
    if layer.bias is not None:
        nn.init.zeros_(layer.bias)


def build_mlp(
    input_dim: int,
    hidden_dims: Sequence[int],
    output_dim: int,
    layer_norm: bool = False,
) -> nn.Sequential:
    """An MLP ``[Linear -> GELU(tanh) -> (LayerNorm)] * len(hidden_dims) -> Linear`` with reference init.

    Run it with :func:`mlp_forward` to choose the compute precision (calling the Sequential is the fp32 forward).

    :param input_dim: input features
    :param hidden_dims: widths of the hidden layers
    :param output_dim: output features
    :param layer_norm: add a LayerNorm (eps 1e-6) after each hidden activation
    """
    layers: list[nn.Module] = []
    last = input_dim
    for width in hidden_dims:
        layers += [nn.Linear(last, width), nn.GELU(approximate="tanh")]
        if layer_norm:
            layers.append(nn.LayerNorm(width, eps=LAYER_NORM_EPS))
        last = width
    layers.append(nn.Linear(last, output_dim))
    mlp = nn.Sequential(*layers)
    for module in mlp:
        if isinstance(module, nn.Linear):
            init_linear_(module)
    return mlp


def _mlp_layers(mlp: nn.Sequential) -> list[tuple[nn.Linear, nn.LayerNorm | None]]:
    """The (Linear, optional LayerNorm) pairs of a :func:`build_mlp` network, the output layer last."""
    pairs: list[tuple[nn.Linear, nn.LayerNorm | None]] = []
    for module in mlp:
        if isinstance(module, nn.Linear):
            pairs.append((module, None))
        elif isinstance(module, nn.LayerNorm):
            pairs[-1] = (pairs[-1][0], module)
    return pairs


def first_layer_term(mlp: nn.Sequential, leading: th.Tensor, precision: str = "fp32") -> th.Tensor:
    """``leading @ W[:, :k].T + b``: the part of the first layer that depends on the first ``k`` input features.

    The flows' and critics' inputs start with the observation; its term can be computed once and reused over many
    inputs (the BC flow loss and every Euler step, QC's N candidates and K steps) with
    ``mlp_forward(mlp, rest, precision, first_term=...)``.

    :param mlp: a :func:`build_mlp` network
    :param leading: (..., k) the leading input features
    :param precision: 'fp32' or 'bf16'
    """
    dtype = compute_dtype(precision)
    first = _mlp_layers(mlp)[0][0]
    return F.linear(cast(leading, dtype), cast(first.weight[:, : leading.shape[-1]], dtype), cast(first.bias, dtype))


def mlp_forward(
    mlp: nn.Sequential, x: th.Tensor, precision: str = "fp32", first_term: th.Tensor | None = None
) -> th.Tensor:
    """Forward of a :func:`build_mlp` network in a compute precision (see :mod:`sb3_cfp.common.precision`).

    :param mlp: the network
    :param x: (..., in_features), or with ``first_term`` only the features after the leading ones
    :param precision: 'fp32' or 'bf16' (hidden-layer matmuls; the output layer is fp32)
    :param first_term: :func:`first_layer_term` of the leading features, broadcastable to the first layer's output
    :return: (..., out_features), fp32
    """
    dtype = compute_dtype(precision)
    pairs = _mlp_layers(mlp)
    h = x
    for i, (linear, norm) in enumerate(pairs[:-1]):
        if i == 0 and first_term is not None:
            skip = linear.in_features - x.shape[-1]
            h = first_term + cast(h, dtype) @ cast(linear.weight[:, skip:], dtype).T
        else:
            h = F.linear(cast(h, dtype), cast(linear.weight, dtype), cast(linear.bias, dtype))
        h = gelu_tanh(h)
        if norm is not None:
            h = F.layer_norm(h.float(), norm.normalized_shape, norm.weight, norm.bias, norm.eps)
    out = pairs[-1][0]
    return F.linear(h.float(), out.weight, out.bias)


class EnsembleLinear(nn.Module):
    """E independent linear layers evaluated in one batched matmul.

    :param num_members: ensemble size E
    :param in_features: input features
    :param out_features: output features
    """

    def __init__(self, num_members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        self.num_members = num_members
        self.in_features = in_features
        self.out_features = out_features
        self.weight = nn.Parameter(th.empty(num_members, in_features, out_features))
        self.bias = nn.Parameter(th.empty(num_members, 1, out_features))
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Independent Xavier-uniform draw per member, zero bias."""
        bound = math.sqrt(6.0 / (self.in_features + self.out_features))
        with th.no_grad():
            self.weight.uniform_(-bound, bound)
            self.bias.zero_()

    def forward(self, x: th.Tensor, detach_params: bool = False, dtype: th.dtype = th.float32) -> th.Tensor:
        """:param x: (E, B, in_features)
        :param detach_params: use the parameters without tracking their gradient (the input still is)
        :param dtype: compute dtype of the matmul (bf16: the fp32 parameters are cast, gradients reach them)
        :return: (E, B, out_features)
        """
        return th.baddbmm(
            cast(self.bias, dtype, detach_params), cast(x, dtype), cast(self.weight, dtype, detach_params)
        )


class EnsembleLayerNorm(nn.Module):
    """LayerNorm over the last dim with a separate affine transform per ensemble member.

    :param num_members: ensemble size E
    :param features: normalised features
    :param eps: numerical epsilon (reference: 1e-6)
    """

    def __init__(self, num_members: int, features: int, eps: float = LAYER_NORM_EPS) -> None:
        super().__init__()
        self.features = features
        self.eps = eps
        self.weight = nn.Parameter(th.ones(num_members, 1, features))
        self.bias = nn.Parameter(th.zeros(num_members, 1, features))

    def reset_parameters(self) -> None:
        with th.no_grad():
            self.weight.fill_(1.0)
            self.bias.zero_()

    def forward(self, x: th.Tensor, detach_params: bool = False) -> th.Tensor:
        """Normalise in fp32 (whatever the input dtype) and apply each member's affine transform."""
        weight, bias = cast(self.weight, th.float32, detach_params), cast(self.bias, th.float32, detach_params)
        x = nn.functional.layer_norm(x.float(), (self.features,), eps=self.eps)
        return x * weight + bias


class EnsembleMLP(nn.Module):
    """E independently initialised MLPs on the same input, evaluated as one batched network.

    Same layer order as :func:`build_mlp`. The output layer has ``output_dim`` units per member.

    :param num_members: ensemble size E
    :param input_dim: input features
    :param hidden_dims: hidden widths
    :param output_dim: output features per member
    :param layer_norm: LayerNorm after each hidden activation
    """

    def __init__(
        self,
        num_members: int,
        input_dim: int,
        hidden_dims: Sequence[int],
        output_dim: int = 1,
        layer_norm: bool = True,
    ) -> None:
        super().__init__()
        self.num_members = num_members
        self.layers = nn.ModuleList()
        self.norms = nn.ModuleList()
        last = input_dim
        for width in hidden_dims:
            self.layers.append(EnsembleLinear(num_members, last, width))
            self.norms.append(EnsembleLayerNorm(num_members, width) if layer_norm else nn.Identity())
            last = width
        self.output = EnsembleLinear(num_members, last, output_dim)

    def reset_parameters(self) -> None:
        """Re-draw every parameter from the reference initialisation."""
        for module in self.modules():
            if isinstance(module, (EnsembleLinear, EnsembleLayerNorm)):
                module.reset_parameters()

    def forward(
        self,
        x: th.Tensor,
        detach_params: bool = False,
        precision: str = "fp32",
        first_term: th.Tensor | None = None,
    ) -> th.Tensor:
        """:param x: (B, input_dim), shared by all members, or (E, B, input_dim); with ``first_term`` only the
            features after the leading ones
        :param detach_params: evaluate without gradient into the parameters (gradient still reaches ``x``)
        :param precision: 'fp32' or 'bf16' (hidden-layer matmuls; LayerNorm and the output layer stay fp32)
        :param first_term: (E, B, width) the first layer's pre-activation share of the leading features
            (:meth:`first_layer_term`), added to the first layer's output
        :return: (E, B, output_dim), fp32
        """
        dtype = compute_dtype(precision)
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(self.num_members, -1, -1)
        for i, (layer, norm) in enumerate(zip(self.layers, self.norms)):
            if i == 0 and first_term is not None:
                skip = layer.in_features - x.shape[-1]
                weight = cast(layer.weight[:, skip:], dtype, detach_params)
                h = first_term + th.bmm(cast(x, dtype), weight)
            else:
                h = layer(x, detach_params, dtype)
            x = gelu_tanh(h)
            x = norm(x, detach_params) if isinstance(norm, EnsembleLayerNorm) else x
        return self.output(x.float(), detach_params)

    def first_layer_term(self, leading: th.Tensor, precision: str = "fp32", detach_params: bool = False) -> th.Tensor:
        """``leading @ W[:, :k] + b`` per member: the first layer's share of the first ``k`` input features.

        :param leading: (B, k)
        :param precision: 'fp32' or 'bf16'
        :param detach_params: no gradient into the parameters
        :return: (E, B, width)
        """
        dtype = compute_dtype(precision)
        first = self.layers[0]
        weight = cast(first.weight[:, : leading.shape[-1]], dtype, detach_params)
        return th.baddbmm(
            cast(first.bias, dtype, detach_params), cast(leading, dtype).expand(self.num_members, -1, -1), weight
        )


class CriticEnsemble(nn.Module):
    """Q_phi(s, a) for E members: ``concat(s, a) -> EnsembleMLP -> (E, B)``.

    ``a`` is a single action (FQL) or a flattened action chunk of ``h * A`` dims (QC, QCFQL).

    :param obs_dim: observation features
    :param action_dim: (chunk) action features
    :param hidden_dims: hidden widths (reference: 4 x 512)
    :param num_critics: ensemble size E (paper: 2)
    :param layer_norm: LayerNorm in hidden layers (reference: on)
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        hidden_dims: Sequence[int],
        num_critics: int = 2,
        layer_norm: bool = True,
    ) -> None:
        super().__init__()
        self.num_critics = num_critics
        self.net = EnsembleMLP(num_critics, obs_dim + action_dim, hidden_dims, 1, layer_norm)
        self.precision = "fp32"  # the policy sets its precision on every network

    def reset_parameters(self) -> None:
        self.net.reset_parameters()

    def forward(self, obs: th.Tensor, actions: th.Tensor, detach_params: bool = False) -> th.Tensor:
        """:param obs: (..., obs_dim) with a leading batch dim B (and optionally N candidates: (B, N, obs_dim))
        :param actions: (..., action_dim), same leading dims as ``obs``
        :param detach_params: no gradient into phi (used by the actor's Q-loss)
        :return: (E, ...) Q values, fp32
        """
        lead = obs.shape[:-1]
        x = th.cat([obs, actions], dim=-1).reshape(-1, obs.shape[-1] + actions.shape[-1])
        q = self.net(x, detach_params, self.precision).squeeze(-1)
        return q.reshape(self.num_critics, *lead)

    def candidates(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """Q of N candidate actions per state, the observation's share of the first layer computed once per state.

        :param obs: (B, obs_dim)
        :param actions: (B, N, action_dim)
        :return: (E, B, N) Q values, fp32 (the same values as ``forward`` on the repeated observations)
        """
        batch, num = actions.shape[:2]
        term = self.net.first_layer_term(obs, self.precision)  # (E, B, W)
        term = term.unsqueeze(2).expand(-1, -1, num, -1).reshape(self.num_critics, batch * num, -1)
        q = self.net(actions.reshape(batch * num, -1), False, self.precision, first_term=term).squeeze(-1)
        return q.reshape(self.num_critics, batch, num)


def aggregate_q(q: th.Tensor, how: str) -> th.Tensor:
    """Aggregate ensemble values over the member axis 0 (``q_agg`` of the references: 'mean' or 'min').

    :param q: (E, ...) values
    :param how: 'mean' or 'min'
    """
    return q.mean(dim=0) if check_q_agg(how) == "mean" else q.min(dim=0).values


@th.no_grad()
def polyak_update_(params: Sequence[th.Tensor], target_params: Sequence[th.Tensor], tau: float) -> None:
    """``target <- tau * params + (1 - tau) * target`` in place, fused over all tensors.

    :param params: source tensors
    :param target_params: target tensors, same order and shapes
    :param tau: interpolation factor in (0, 1]
    """
    th._foreach_lerp_(list(target_params), list(params), tau)
