"""The shared loss pieces: pure functions, called by the algorithms and never calling back into the base class."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch as th
from helpers import make_model, offline_batch

from sb3_cfp.common import base
from sb3_cfp.common.networks import CriticEnsemble
from sb3_cfp.common.objective import (
    DivergenceError,
    compiled_or_none,
    divergence_error,
    draw_noise,
    q_term,
    td_loss,
    total_loss,
)

FAMILIES = ["fql", "qc", "qcfql", "qcfql_nstep"]


@pytest.mark.parametrize("key", FAMILIES)
def test_an_update_runs_no_loss_maths_in_the_base_class(key: str) -> None:
    """Of the base class, one update calls only the update step and the sum of the losses."""
    model = make_model(key)
    batch = offline_batch(model)
    called: set[str] = set()
    base_file = str(Path(base.__file__).resolve())

    def profile(frame, event, arg) -> None:  # noqa: ANN001  (sys.setprofile's callback)
        if event == "call" and str(Path(frame.f_code.co_filename).resolve()) == base_file:
            called.add(frame.f_code.co_name)

    sys.setprofile(profile)
    try:
        model._gradient_step(batch, critic=True, q_loss=True)
    finally:
        sys.setprofile(None)
    assert called == {"_gradient_step", "_losses"}


@pytest.mark.parametrize("key", ["fql", "qc_cfp"])
def test_noise_is_drawn_in_a_fixed_order(key: str) -> None:
    """TD-target noise, flow path start, flow time, actor noise: the order every seeded run depends on."""
    policy = make_model(key).policy
    th.manual_seed(7)
    noise = draw_noise(policy, 5, critic=True)
    th.manual_seed(7)
    expected = (policy.target_noise(5), th.randn(5, policy.chunk_dim), th.rand(5, 1), th.randn(5, policy.chunk_dim))
    for drawn, reference in zip(noise, expected):
        assert th.equal(drawn, reference)
    th.manual_seed(7)
    without_critic = draw_noise(policy, 5, critic=False)
    th.manual_seed(7)
    assert without_critic.target is None and th.equal(without_critic.x0, th.randn(5, policy.chunk_dim))


@pytest.mark.parametrize("normalize", [False, True])
def test_q_term_reaches_the_actor_through_the_action_only(normalize: bool) -> None:
    critic = CriticEnsemble(4, 2, [8, 8], num_critics=2)
    obs, actions = th.randn(6, 4), th.randn(6, 2, requires_grad=True)
    loss, info = q_term(critic, obs, actions, normalize=normalize)
    loss.backward()
    assert all(p.grad is None for p in critic.parameters())
    assert actions.grad is not None and actions.grad.abs().sum() > 0
    assert info["q_pi"].item() == pytest.approx(critic(obs, actions).mean().item())
    if normalize:  # -mean(Q) / mean(|Q|) lies in [-1, 1]
        assert abs(loss.item()) <= 1.0 + 1e-6


def test_total_loss_adds_the_td_loss_only_when_the_critic_trains() -> None:
    model = make_model("qcfql")
    batch = offline_batch(model)
    noise = draw_noise(model.policy, 16, critic=True)
    actor_loss, actor_info = th.tensor(2.0), {"bc_flow_loss": th.tensor(1.5)}
    alone, alone_info = total_loss(actor_loss, actor_info)
    assert alone is actor_loss and set(alone_info) == {"bc_flow_loss", "actor_loss"}
    critic_terms = td_loss(model.policy, batch, model.gamma**model.horizon, model.q_agg, noise.target)
    both, both_info = total_loss(actor_loss, actor_info, critic_terms)
    assert both.item() == pytest.approx(2.0 + critic_terms[0].item())
    assert {"critic_loss", "q_mean", "target_mean", "bc_flow_loss", "actor_loss"} == set(both_info)


def test_divergence_error_names_the_non_finite_terms_or_the_gradient() -> None:
    info = {"bc_flow_loss": th.tensor(1.0), "critic_loss": th.tensor(float("nan"))}
    error = divergence_error("FQL", "offline update 4 (update 4 overall)", info, 3.0, None)
    assert isinstance(error, DivergenceError)
    assert str(error).startswith("FQL: non-finite critic_loss in the offline update 4 (update 4 overall); the update")
    assert "none saved" in str(error)
    finite = {"bc_flow_loss": th.tensor(1.0)}
    error = divergence_error("QC", "online update at env step 9", finite, float("inf"), "run/ckpt.zip")
    assert "non-finite the gradient (norm inf)" in str(error) and str(error).endswith("run/ckpt.zip")


def test_compile_fallback_warns_and_lets_a_divergence_through() -> None:
    def broken() -> dict:
        raise RuntimeError("simulated compiler failure")

    with pytest.warns(UserWarning, match="QCFQL: torch.compile of the update failed.*simulated compiler failure"):
        assert compiled_or_none(broken, "QCFQL") is None

    def refused() -> dict:
        raise DivergenceError("non-finite critic_loss")

    with pytest.raises(DivergenceError, match="non-finite critic_loss"):
        compiled_or_none(refused, "QCFQL")
    info = {"critic_loss": th.tensor(0.5)}
    assert compiled_or_none(lambda: info, "QCFQL") is info
