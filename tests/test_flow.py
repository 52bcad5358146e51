"""Flow-matching BC loss, Euler time grid and integration against hand computations."""

from __future__ import annotations

import pytest
import torch as th
from torch import nn

from sb3_cfp.common.flow import euler_integrate, euler_times, flow_matching_loss


class Recorder(nn.Module):
    """v(s, x, t) = s_0 * x + t, recording the time inputs."""

    def __init__(self) -> None:
        super().__init__()
        self.times: list[float] = []

    def forward(self, obs: th.Tensor, x: th.Tensor, t: th.Tensor) -> th.Tensor:
        self.times.append(float(t.flatten()[0]))
        return obs[..., :1] * x + t


def test_euler_time_grid() -> None:
    assert euler_times(4) == [0.0, 0.25, 0.5, 0.75]
    field = Recorder()
    euler_integrate(field, th.zeros(2, 1), th.zeros(2, 3), 10)
    assert field.times == pytest.approx([i / 10 for i in range(10)])
    with pytest.raises(ValueError):
        euler_times(0)


def test_euler_integration_hand_computed_and_clip_only_at_end() -> None:
    # v = s0 * x + t with K = 2: x1 = z + 0.5 * s0 * z, x2 = x1 + 0.5 * (s0 * x1 + 0.5)
    z = th.tensor([[0.4], [6.0]])
    obs = th.tensor([[1.0], [-1.5]])
    x1 = z + 0.5 * obs * z
    x2 = x1 + 0.5 * (obs * x1 + 0.5)
    th.testing.assert_close(euler_integrate(Recorder(), obs, z, 2, clip=False), x2)
    th.testing.assert_close(euler_integrate(Recorder(), obs, z, 2), x2.clamp(-1, 1))
    # row 2 leaves [-1, 1] after step 1 (1.5) and comes back (0.625); clipping midway would give 0.5
    assert x1[1].item() == pytest.approx(1.5) and x2[1].item() == pytest.approx(0.625)


def test_flow_matching_loss_hand_computed_with_valid_mask() -> None:
    class Const(nn.Module):
        def forward(self, obs: th.Tensor, x: th.Tensor, t: th.Tensor) -> th.Tensor:
            return th.zeros_like(x)

    actions = th.tensor([[1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 1.0, 1.0]])  # B=2, h=2, A=2
    noise = th.tensor([[0.0, 1.0, 1.0, 0.0], [1.0, 1.0, 0.0, 0.0]])
    times = th.tensor([[0.3], [0.9]])
    valid = th.tensor([[1.0, 1.0], [1.0, 0.0]])
    loss = flow_matching_loss(Const(), th.zeros(2, 1), actions, valid=valid, noise=noise, times=times)
    u = actions - noise  # target velocity; the prediction is 0
    err = u.pow(2).reshape(2, 2, 2) * valid.unsqueeze(-1)
    assert loss.item() == pytest.approx(err.sum().item() / 8)  # divides by B*h*A, invalid entries included
    unmasked = flow_matching_loss(Const(), th.zeros(2, 1), actions, noise=noise, times=times)
    assert unmasked.item() == pytest.approx(u.pow(2).mean().item())


def test_flow_matching_loss_uses_linear_path() -> None:
    seen = {}

    class Spy(nn.Module):
        def forward(self, obs: th.Tensor, x: th.Tensor, t: th.Tensor) -> th.Tensor:
            seen["x"], seen["t"] = x, t
            return x

    a, z, t = th.tensor([[2.0]]), th.tensor([[-1.0]]), th.tensor([[0.25]])
    loss = flow_matching_loss(Spy(), th.zeros(1, 1), a, noise=z, times=t)
    assert seen["x"].item() == pytest.approx(0.75 * -1.0 + 0.25 * 2.0)
    assert loss.item() == pytest.approx((seen["x"].item() - 3.0) ** 2)
