"""The classic mistakes: gradients, targets, Polyak, phases and the CFP critic reset."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest
import torch as th
from helpers import PointEnv, make_model, offline_batch

from sb3_cfp import ALGORITHMS
from sb3_cfp.common.buffers import ChunkSamples
from sb3_cfp.common.objective import StepNoise, draw_noise, td_loss

CFP_KEYS = sorted(k for k, c in ALGORITHMS.items() if c.paradigm == "cfp")
Q_BACKPROP_KEYS = ["fql", "qcfql", "qcfql_nstep"]


def _params(module: th.nn.Module) -> dict[str, th.Tensor]:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def _equal(a: dict[str, th.Tensor], b: dict[str, th.Tensor]) -> bool:
    return a.keys() == b.keys() and all(th.equal(a[k], b[k]) for k in a)


def _td_loss(model, batch: ChunkSamples, noise: StepNoise) -> tuple[th.Tensor, dict[str, th.Tensor]]:
    return td_loss(model.policy, batch, model.gamma**model.horizon, model.q_agg, noise.target)


@pytest.mark.parametrize("key", Q_BACKPROP_KEYS)
def test_actor_loss_sends_no_gradient_to_critic(key: str) -> None:
    model = make_model(key)
    loss, info = model._actor_loss(offline_batch(model), draw_noise(model.policy, 16, critic=True), q_loss=True)
    loss.backward()
    assert "q_loss" in info
    assert all(p.grad is None for p in model.policy.critic.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.policy.actor_parameters())


@pytest.mark.parametrize("key", ["fql", "qcfql"])
def test_distillation_target_is_gradient_free(key: str) -> None:
    """With the Q-loss off, the BC flow's gradient is exactly the gradient of L_Flow alone."""
    model = make_model(key)
    batch = offline_batch(model)
    flow = model.policy.actor_bc_flow
    noise = draw_noise(model.policy, 16, critic=False)
    loss, _ = model._actor_loss(batch, noise, q_loss=False)
    full = th.autograd.grad(loss, list(flow.parameters()))
    from sb3_cfp.common.flow import flow_matching_loss

    bc = flow_matching_loss(
        flow, batch.observations, batch.actions.flatten(1), valid=batch.valid, noise=noise.x0, times=noise.t
    )
    bc_only = th.autograd.grad(bc, list(flow.parameters()))
    for a, b in zip(full, bc_only):
        th.testing.assert_close(a, b)


@pytest.mark.parametrize("key", ["fql", "qc"])
def test_polyak_uses_pre_update_critic_and_both_losses_share_parameters(key: str) -> None:
    model = make_model(key, tau=0.1)
    policy = model.policy
    with th.no_grad():
        for p in policy.critic.parameters():
            p.add_(0.05)  # make critic and target differ
    old_critic, old_target = _params(policy.critic), _params(policy.critic_target)
    model._gradient_step(offline_batch(model), critic=True, q_loss=True)
    new_target = _params(policy.critic_target)
    for k in old_target:
        th.testing.assert_close(new_target[k], 0.1 * old_critic[k] + 0.9 * old_target[k])
    assert not _equal(_params(policy.critic), old_critic)


@pytest.mark.parametrize("key", CFP_KEYS)
def test_cfp_offline_phase_leaves_critic_untouched(key: str) -> None:
    model = make_model(key, offline_steps=5)
    critic, target, actor = (
        _params(model.policy.critic),
        _params(model.policy.critic_target),
        _params(model.policy.actor_bc_flow),
    )
    model.pretrain_bc()
    assert _equal(_params(model.policy.critic), critic)
    assert _equal(_params(model.policy.critic_target), target)
    assert len(model.policy.critic_optimizer.state) == 0
    assert not _equal(_params(model.policy.actor_bc_flow), actor)  # the actor did train


def test_o2o_offline_phase_trains_critic() -> None:
    model = make_model("qcfql", offline_steps=5)
    critic = _params(model.policy.critic)
    model.pretrain()
    assert not _equal(_params(model.policy.critic), critic)
    with pytest.raises(RuntimeError, match="conventional O2O"):
        model.reset_critic_and_warmup()


@pytest.mark.parametrize("key", CFP_KEYS)
def test_reset_gives_fresh_critic_and_keeps_actor(key: str) -> None:
    model = make_model(key, offline_steps=5, warmup_steps=0)
    model.pretrain_bc()
    with th.no_grad():  # pretend the critic had been trained, so a reset is visible
        for p in model.policy.critic.parameters():
            p.add_(0.3)
    model.policy.critic_optimizer.state[next(model.policy.critic.parameters())] = {"step": th.tensor(9.0)}
    stale_critic = _params(model.policy.critic)
    actor = {
        n: _params(m)
        for n, m in (("flow", model.policy.actor_bc_flow), ("onestep", model.policy.actor_onestep))
        if m is not None
    }
    actor_opt = copy.deepcopy(model.policy.actor_optimizer.state_dict())
    old_critic_opt = model.policy.critic_optimizer
    model.reset_critic_and_warmup()
    fresh = _params(model.policy.critic)
    assert not any(th.equal(fresh[k], stale_critic[k]) for k in fresh if "weight" in k and fresh[k].numel() > 1)
    for k, v in fresh.items():  # reference init: zero biases, unit LN scales, Xavier-bounded weights
        if k.endswith("bias"):
            assert th.all(v == 0), k
        elif "norms" in k:
            assert th.all(v == 1), k
        else:
            fan_in, fan_out = v.shape[-2:]
            assert v.abs().max() <= (6 / (fan_in + fan_out)) ** 0.5
    assert _equal(_params(model.policy.critic_target), fresh)
    assert model.policy.critic_optimizer is not old_critic_opt and len(model.policy.critic_optimizer.state) == 0
    assert model.critic is model.policy.critic
    for name, module in (("flow", model.policy.actor_bc_flow), ("onestep", model.policy.actor_onestep)):
        if module is not None:
            assert _equal(_params(module), actor[name])
    new_actor_opt = model.policy.actor_optimizer.state_dict()
    assert new_actor_opt["state"].keys() == actor_opt["state"].keys() and len(actor_opt["state"]) > 0
    for idx, state in actor_opt["state"].items():
        for k, v in state.items():
            assert th.equal(new_actor_opt["state"][idx][k], v)


@pytest.mark.parametrize("key", CFP_KEYS)
def test_warmup_samples_offline_data_only_and_ablation_switch(key: str) -> None:
    model = make_model(key, offline_steps=2, warmup_steps=3, warmup_q_loss=False)
    sources = []
    original = model.replay_buffer.sample

    def spy(batch_size, env=None, source="all"):
        sources.append(source)
        return original(batch_size, env, source)

    model.replay_buffer.sample = spy
    q_flags = []
    original_loss = model._actor_loss

    def loss_spy(batch, noise, q_loss):
        q_flags.append(q_loss)
        return original_loss(batch, noise, q_loss)

    model._actor_loss = loss_spy
    model.pretrain_bc()
    model.reset_critic_and_warmup()
    assert sources == ["offline"] * 5
    assert q_flags == [False] * 5  # the ablation: no Q-loss during warm-up (nor offline)
    model.learn(2)
    assert sources[-1] == "all" and q_flags[-1] is True  # online: always the full objective


def test_nstep_q_gradient_reaches_flow_but_not_in_qc() -> None:
    nstep = make_model("qcfql_nstep")
    batch = offline_batch(nstep)
    flow = list(nstep.policy.actor_bc_flow.parameters())
    noise = draw_noise(nstep.policy, 16, critic=True)
    with_q = th.autograd.grad(nstep._actor_loss(batch, noise, q_loss=True)[0], flow)
    without_q = th.autograd.grad(nstep._actor_loss(batch, noise, q_loss=False)[0], flow)
    assert sum((a - b).abs().sum() for a, b in zip(with_q, without_q)) > 0

    qc = make_model("qc")
    batch = offline_batch(qc)
    noise = draw_noise(qc.policy, 16, critic=True)
    loss_a = qc._actor_loss(batch, noise, q_loss=True)[0]
    with th.no_grad():
        for p in qc.policy.critic.parameters():
            p.mul_(3.0)
    loss_b = qc._actor_loss(batch, noise, q_loss=True)[0]
    assert loss_a.item() == loss_b.item()  # the critic does not enter QC's actor loss
    assert loss_a.grad_fn is not None
    assert all(p.grad is None for p in qc.policy.critic.parameters())


def test_best_of_n_selects_with_online_critic_and_values_with_target() -> None:
    model = make_model("qc", num_samples=8)
    policy = model.policy
    with th.no_grad():
        for p in policy.critic_target.parameters():
            p.add_(0.5 * th.randn_like(p))
    obs = th.randn(32, 4)
    noise = th.randn(32, 8, policy.chunk_dim)
    chosen, scores = policy.best_of_n(obs, noise)
    obs_rep = obs.unsqueeze(1).expand(32, 8, 4)
    from sb3_cfp.common.flow import euler_integrate

    candidates = euler_integrate(policy.actor_bc_flow, obs_rep, noise, policy.flow_steps)
    online_idx = policy.critic(obs_rep, candidates).mean(0).argmax(1)
    target_idx = policy.critic_target(obs_rep, candidates).mean(0).argmax(1)
    assert not th.equal(online_idx, target_idx)  # the test can tell the two critics apart
    th.testing.assert_close(chosen, candidates[th.arange(32), online_idx])

    batch = offline_batch(model, 32)
    step_noise = draw_noise(model.policy, 32, critic=True)
    a_next = policy.sample_chunks(batch.next_observations, noise=step_noise.target)
    expected = batch.rewards + model.gamma**model.horizon * batch.masks * policy.critic_target(
        batch.next_observations, a_next
    ).mean(0)
    _, info = _td_loss(model, batch, step_noise)
    assert info["target_mean"].item() == pytest.approx(expected.mean().item(), rel=1e-5)


def test_critic_target_uses_gamma_h_and_drops_crossing_chunks() -> None:
    model = make_model("qcfql", horizon=3, gamma=0.9)
    policy = model.policy
    obs, next_obs = th.randn(4, 4), th.randn(4, 4)
    actions = th.rand(4, 3, 2) * 2 - 1
    rewards = th.tensor([1.0, -2.0, 0.5, 3.0])
    masks = th.tensor([1.0, 0.0, 1.0, 1.0])
    valid = th.tensor([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    batch = ChunkSamples(obs, actions, next_obs, rewards, masks, valid)
    noise = draw_noise(model.policy, 4, critic=True)
    a_next = policy.sample_chunks(next_obs, noise=noise.target)
    q_next = policy.critic_target(next_obs, a_next).mean(0)
    y = rewards + 0.9**3 * masks * q_next
    q = policy.critic(obs, actions.flatten(1))
    expected = ((q - y).pow(2) * valid[:, -1]).mean()
    loss, _ = _td_loss(model, batch, noise)
    th.testing.assert_close(loss, expected)
    # samples whose chunk crossed an episode end have no influence at all
    crazy = ChunkSamples(obs, actions, next_obs, rewards + th.tensor([0.0, 0.0, 1e6, -1e6]), masks, valid)
    th.testing.assert_close(_td_loss(model, crazy, noise)[0], expected)


@pytest.mark.parametrize("key", sorted(ALGORITHMS))
def test_deterministic_predict_is_deterministic_and_default_is_stochastic(key: str) -> None:
    model = make_model(key)
    model.learn(3)  # a trained critic, so that QC's best-of-N has something to choose with
    obs = np.random.default_rng(0).normal(size=(3, 4)).astype(np.float32)
    state = None if model.horizon == 1 else model.policy.predict(obs)[1]  # open-loop callers pass a state
    start = np.ones(3, dtype=bool)
    a1, _ = model.predict(obs, state=state, episode_start=start, deterministic=True)
    a2, _ = model.predict(obs, state=state, episode_start=start, deterministic=True)
    np.testing.assert_array_equal(a1, a2)
    s1, _ = model.predict(obs, state=state, episode_start=start)
    s2, _ = model.predict(obs, state=state, episode_start=start)
    assert not np.allclose(s1, s2)  # the paper's protocol: noise is sampled


@pytest.mark.parametrize("key", sorted(ALGORITHMS))
def test_sb3s_deterministic_evaluation_warns_once(key: str) -> None:
    from stable_baselines3.common.evaluation import evaluate_policy

    from sb3_cfp.common.policies import DeterministicActionWarning

    model = make_model(key)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeterministicActionWarning)
        evaluate_policy(model, PointEnv(max_steps=3), n_eval_episodes=1, deterministic=False)  # the paper's protocol
    with pytest.warns(DeterministicActionWarning, match="not the policy the paper evaluates") as record:
        evaluate_policy(model, PointEnv(max_steps=3), n_eval_episodes=2)  # SB3's default: deterministic=True
    assert len([w for w in record if w.category is DeterministicActionWarning]) == 1  # once, not per step


def test_predict_without_state_warns_once_for_chunks() -> None:
    model = make_model("qcfql")
    obs = np.zeros((1, 4), np.float32)
    with pytest.warns(UserWarning, match="closed loop") as record:
        model.predict(obs)
    # through SB3's predict into the policy's: the warning points at the user's call, this line
    assert [w.filename for w in record if "closed loop" in str(w.message)] == [__file__]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.predict(obs)  # once only
        make_model("fql").predict(obs)  # h = 1: nothing to warn about


def test_actions_respect_non_unit_action_bounds() -> None:
    model = make_model("qcfql", env=PointEnv(action_high=2.0))
    model.ensure_offline_data()
    from helpers import make_dataset

    np.testing.assert_allclose(model.replay_buffer.offline_actions, make_dataset(4).actions / 2.0, atol=1e-6)
    th.manual_seed(0)
    actions, _ = model.predict(np.zeros((64, 4), np.float32))
    assert np.abs(actions).max() <= 2.0 and np.abs(actions).max() > 1.0
