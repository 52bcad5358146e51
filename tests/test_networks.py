"""Reference MLP layout and init, batched critic ensemble, Polyak update."""

from __future__ import annotations

import math

import torch as th
from torch import nn

from sb3_cfp.common.networks import CriticEnsemble, EnsembleMLP, aggregate_q, build_mlp, polyak_update_


def test_mlp_layout_and_init() -> None:
    th.manual_seed(0)
    mlp = build_mlp(6, [64, 64], 3, layer_norm=True)
    kinds = [type(m) for m in mlp]
    assert kinds == [nn.Linear, nn.GELU, nn.LayerNorm, nn.Linear, nn.GELU, nn.LayerNorm, nn.Linear]
    assert mlp[1].approximate == "tanh" and mlp[2].eps == 1e-6
    for layer in (m for m in mlp if isinstance(m, nn.Linear)):
        bound = math.sqrt(6 / (layer.in_features + layer.out_features))
        assert layer.weight.abs().max() <= bound and layer.weight.abs().max() > 0.8 * bound
        assert th.all(layer.bias == 0)


def test_ensemble_equals_separate_members() -> None:
    th.manual_seed(0)
    ens = EnsembleMLP(3, 5, [16, 16], 1, layer_norm=True)
    with th.no_grad():
        for p in ens.parameters():
            p.add_(0.1 * th.randn_like(p))  # non-trivial LN affine params too
    x = th.randn(7, 5)
    out = ens(x)
    assert out.shape == (3, 7, 1)
    for e in range(3):
        h = x
        for layer, norm in zip(ens.layers, ens.norms):
            h = nn.functional.gelu(h @ layer.weight[e] + layer.bias[e], approximate="tanh")
            h = nn.functional.layer_norm(h, (h.shape[-1],), eps=1e-6) * norm.weight[e] + norm.bias[e]
        ref = h @ ens.output.weight[e] + ens.output.bias[e]
        th.testing.assert_close(out[e], ref)
    assert not th.allclose(out[0], out[1])  # members are initialised independently


def test_critic_detach_params_blocks_parameter_gradient_only() -> None:
    critic = CriticEnsemble(3, 2, [8], num_critics=2)
    obs, act = th.randn(4, 3), th.randn(4, 2, requires_grad=True)
    critic(obs, act, detach_params=True).sum().backward()
    assert act.grad is not None and act.grad.abs().sum() > 0
    assert all(p.grad is None for p in critic.parameters())
    q = critic(obs.unsqueeze(1).expand(4, 5, 3), th.randn(4, 5, 2))
    assert q.shape == (2, 4, 5)


def test_aggregate_and_polyak() -> None:
    q = th.tensor([[1.0, 4.0], [3.0, 2.0]])
    th.testing.assert_close(aggregate_q(q, "mean"), th.tensor([2.0, 3.0]))
    th.testing.assert_close(aggregate_q(q, "min"), th.tensor([1.0, 2.0]))
    src, tgt = [th.ones(3), th.full((2,), 2.0)], [th.zeros(3), th.zeros(2)]
    polyak_update_(src, tgt, 0.25)
    th.testing.assert_close(tgt[0], th.full((3,), 0.25))
    th.testing.assert_close(tgt[1], th.full((2,), 0.5))
