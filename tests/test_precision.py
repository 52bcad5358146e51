"""The bf16 precision option, the compiled update and QC's blocked best-of-N: fp32 master weights and optimiser
state, close losses on a fixed batch, and the compiled fp32 update equal to the eager one (slow)."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from helpers import make_model

from sb3_cfp import ALGORITHMS
from sb3_cfp.common.networks import CriticEnsemble, mlp_forward
from sb3_cfp.common.objective import draw_noise
from sb3_cfp.common.precision import gelu_tanh

KEYS = sorted(ALGORITHMS)


def _fixed_batch(model, n: int = 32):
    model.ensure_offline_data()
    model.replay_buffer.seed(0)
    return model.replay_buffer.sample(n, source="offline")


@pytest.mark.parametrize("key", KEYS)
def test_bf16_keeps_fp32_master_weights_and_optimizer_state(key: str) -> None:
    model = make_model(key, precision="bf16", offline_steps=3, warmup_steps=2)
    model.learn(3)
    policy = model.policy
    assert policy.precision == "bf16" and policy.critic.precision == "bf16"
    assert all(p.dtype == th.float32 for p in policy.parameters())
    for optimizer in (policy.actor_optimizer, policy.critic_optimizer):
        states = list(optimizer.state.values())
        assert states and all(v.dtype == th.float32 for s in states for k, v in s.items() if k != "step")
    assert policy.actor_optimizer.defaults["fused"] is True  # the single-kernel Adam by default


@pytest.mark.parametrize("key", KEYS)
def test_bf16_losses_are_finite_and_close_to_fp32_on_a_fixed_batch(key: str) -> None:
    fp32 = make_model(key, policy_kwargs=dict(net_arch=[64, 64]))
    bf16 = make_model(key, policy_kwargs=dict(net_arch=[64, 64]), precision="bf16")
    bf16.policy.load_state_dict(fp32.policy.state_dict())
    batch = _fixed_batch(fp32)
    th.manual_seed(0)
    noise = draw_noise(fp32.policy, 32, critic=True)
    total32, info32 = fp32._losses(batch, noise, critic=True, q_loss=True)
    total16, info16 = bf16._losses(batch, noise, critic=True, q_loss=True)
    assert th.isfinite(total16) and total16.dtype == th.float32
    for name, value in info32.items():
        assert info16[name].dtype == th.float32, name
        th.testing.assert_close(info16[name], value, rtol=0.05, atol=0.02)
    # the two modes differ (the option is not a no-op)
    assert not th.equal(total16, total32)


def test_bf16_matmuls_are_bf16_and_q_stays_fp32() -> None:
    critic = CriticEnsemble(4, 2, [32, 32], 2)
    critic.precision = "bf16"
    seen: list[th.dtype] = []
    original = th.baddbmm

    def spy(bias, x, w, *args, **kwargs):
        seen.append(x.dtype)
        return original(bias, x, w, *args, **kwargs)

    th.baddbmm = spy
    try:
        q = critic(th.randn(8, 4), th.randn(8, 2))
    finally:
        th.baddbmm = original
    assert seen[:2] == [th.bfloat16, th.bfloat16] and seen[-1] == th.float32  # hidden bf16, output layer fp32
    assert q.dtype == th.float32


def test_mlp_forward_fp32_is_the_sequential_forward() -> None:
    model = make_model("fql")
    net = model.policy.actor_onestep.net
    x = th.randn(5, net[0].in_features)
    assert th.equal(mlp_forward(net, x), net(x))


def test_gelu_forms_agree() -> None:
    x = th.linspace(-6, 6, 1001)
    compiled = th.compile(gelu_tanh)
    th.testing.assert_close(compiled(x), th.nn.functional.gelu(x, approximate="tanh"), atol=1e-6, rtol=1e-6)


def test_qc_blocked_best_of_n_equals_one_block() -> None:
    model = make_model("qc", num_samples=8)
    model.learn(2)
    policy = model.policy
    obs, noise = th.randn(20, 4), th.randn(20, 8, policy.chunk_dim)
    chosen, scores = policy.best_of_n(obs, noise)
    policy.best_of_n_rows = 24  # 3 states per block, the last one partial
    chosen_b, scores_b = policy.best_of_n(obs, noise)
    th.testing.assert_close(scores_b, scores)
    th.testing.assert_close(chosen_b, chosen)
    # and the reused observation terms give the same scores as the repeated observations
    obs_rep = obs.unsqueeze(1).expand(20, 8, 4)
    from sb3_cfp.common.flow import euler_integrate

    candidates = euler_integrate(policy.actor_bc_flow, obs_rep, noise, policy.flow_steps)
    th.testing.assert_close(policy.critic(obs_rep, candidates).mean(0), scores, rtol=1e-5, atol=1e-5)


def test_bad_precision_is_refused() -> None:
    with pytest.raises(ValueError, match="precision must be one of"):
        make_model("fql", precision="fp16")


@pytest.mark.slow
@pytest.mark.parametrize("key", ["fql_cfp", "qcfql", "qc", "qcfql_nstep"])
def test_compiled_fp32_update_equals_eager(key: str) -> None:
    eager = make_model(key, offline_steps=4, warmup_steps=2)
    compiled = make_model(key, offline_steps=4, warmup_steps=2, compile_update=True)
    for model in (eager, compiled):
        th.manual_seed(0), np.random.seed(0)
        model.learn(2)
    assert compiled._compiled_update is not None and compiled.compile_update is True  # no fallback happened
    for (name, a), (_, b) in zip(eager.policy.state_dict().items(), compiled.policy.state_dict().items()):
        th.testing.assert_close(a, b, rtol=1e-4, atol=1e-5, msg=name)


def test_compile_failure_falls_back_loudly(monkeypatch: pytest.MonkeyPatch) -> None:
    model = make_model("fql", offline_steps=2, compile_update=True)

    def broken(fn, **kwargs):
        def call(*args, **kw):
            raise RuntimeError("simulated compiler failure")

        return call

    monkeypatch.setattr(th, "compile", broken)
    with pytest.warns(UserWarning, match="torch.compile of the update failed.*simulated compiler failure") as record:
        model.pretrain()
    assert {w.filename for w in record if "torch.compile" in str(w.message)} == {__file__}  # the user's line
    assert model.offline_updates == 2 and model.compile_update is False


CPUINFO_AVX2 = "processor\t: 0\nmodel name\t: AMD EPYC\nflags\t\t: fpu sse sse2 avx avx2 fma\n"
CPUINFO_AMX = "processor\t: 0\nflags\t\t: fpu avx2 avx512f avx512_bf16 amx_bf16 amx_tile\n"


def test_cpu_flags_and_emulated_bf16_detection() -> None:
    from sb3_cfp.common.precision import bf16_is_emulated, cpu_flags

    assert cpu_flags(CPUINFO_AVX2) == {"fpu", "sse", "sse2", "avx", "avx2", "fma"}
    assert cpu_flags("processor: 0\n") is None
    assert bf16_is_emulated(cpu_flags(CPUINFO_AVX2), "x86_64") is True
    assert bf16_is_emulated(cpu_flags(CPUINFO_AMX), "x86_64") is False
    assert bf16_is_emulated({"avx512_bf16"}, "x86_64") is False
    assert bf16_is_emulated(cpu_flags(CPUINFO_AVX2), "aarch64") is None  # not judged off x86


@pytest.mark.parametrize("emulated", [True, False])
def test_bf16_on_a_cpu_without_hardware_bf16_warns(emulated: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    import warnings

    from sb3_cfp.common import precision

    monkeypatch.setattr(precision, "bf16_is_emulated", lambda: emulated)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        make_model("fql", precision="bf16")
        make_model("fql")  # fp32 never warns
    messages = [str(w.message) for w in caught if "AMX-BF16" in str(w.message)]
    assert len(messages) == (1 if emulated else 0)
    if emulated:
        assert "precision='fp32'" in messages[0]


def test_the_bf16_warning_points_at_the_users_line(monkeypatch: pytest.MonkeyPatch) -> None:
    import warnings
    from pathlib import Path

    import helpers

    from sb3_cfp.common import precision

    monkeypatch.setattr(precision, "bf16_is_emulated", lambda: True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        make_model("fql_cfp", precision="bf16")  # FQL_CFP.__init__ -> FQL.__init__ -> base __init__ -> the warning
    [warning] = [w for w in caught if "AMX-BF16" in str(w.message)]
    # the first frame outside sb3_cfp and Stable-Baselines3 is make_model's constructor call, in tests/helpers.py
    assert Path(warning.filename).resolve() == Path(helpers.__file__).resolve()


def test_the_compile_cache_goes_where_it_is_kept(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    from torch._inductor.runtime.cache_dir_utils import default_cache_dir

    from sb3_cfp.common.compiled_update import configure_compile_cache

    monkeypatch.setenv("TORCHINDUCTOR_CACHE_DIR", default_cache_dir())  # what torch writes there when it first looks
    monkeypatch.setenv("SB3_CFP_COMPILE_CACHE", str(tmp_path / "ours"))
    assert configure_compile_cache() == tmp_path / "ours" and (tmp_path / "ours").is_dir()
    monkeypatch.setenv("TORCHINDUCTOR_CACHE_DIR", str(tmp_path / "the user's"))  # a user's choice is kept
    assert configure_compile_cache() == tmp_path / "the user's"
