"""Critic-mismatch diagnostic (:mod:`sb3_cfp.diagnostics`): core numerics, toy validation, SB3 API, CLI, callback."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from helpers import PointEnv, assert_readable, make_dataset, record_saved_figures
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_cfp import ALGORITHMS
from sb3_cfp.diagnostics import (
    CriticMismatchCallback,
    RecommendationRule,
    bootstrap_metrics,
    critic_mismatch,
    discounted_returns,
    min_remaining_steps,
    pair_starts,
    recommend,
)
from sb3_cfp.diagnostics.__main__ import main
from sb3_cfp.diagnostics.core import Episode, build_pairs, weighted_spearman
from sb3_cfp.diagnostics.toy import VALIDATION_CONFIG, exact_errors, toy_metrics, toy_validation
from sb3_cfp.toy.mdp import PAPER_MDP, epsilon_greedy_policy, policy_evaluation, value_iteration

TINY = dict(batch_size=16, policy_kwargs=dict(net_arch=[16, 16]), seed=0, phase_log_interval=5)


def tiny_model(key: str, env=None, offline_steps: int = 6, warmup_steps: int = 4, **kwargs):
    """A tiny model of any variant on :class:`PointEnv` (the pattern of ``tests/test_run.py``)."""
    cls = ALGORITHMS[key]
    if cls.paradigm == "cfp":
        kwargs.setdefault("warmup_steps", warmup_steps)
    if key in ("qc", "qc_cfp"):
        kwargs.setdefault("num_samples", 4)
    if key not in ("fql", "fql_cfp"):
        kwargs.setdefault("horizon", 3)
    kwargs.setdefault("dataset", make_dataset(4))
    return cls("MlpPolicy", env if env is not None else PointEnv(), offline_steps=offline_steps, **{**TINY, **kwargs})


def ready(model):
    """Run the phases that give the model a critic: ``pretrain()`` (O2O) or BC + warm-up (CFP)."""
    if model.paradigm == "cfp":
        model.pretrain_bc()
        model.reset_critic_and_warmup()
    else:
        model.pretrain()
    return model


# ---------------------------------------------------------------------------- core
def test_discounted_returns_and_min_remaining() -> None:
    np.testing.assert_allclose(discounted_returns(np.array([1.0, 0.0, 2.0]), 0.5), [1.5, 1.0, 2.0])
    assert min_remaining_steps(0.99, 0.05) == 299  # 0.99^299 = 0.0495 <= 0.05 < 0.99^298
    assert 0.99**299 <= 0.05 < 0.99**298
    assert min_remaining_steps(0.97, 1.0) == 0
    with pytest.raises(ValueError, match="tail_tol"):
        min_remaining_steps(0.99, 0.0)


def test_pair_starts_chunks_and_truncation() -> None:
    # h = 3, T = 10: chunks at 0, 3, 6; the one at 9 is cut by the episode end.
    np.testing.assert_array_equal(pair_starts(10, 3, math.inf, 5), [0, 3, 6])
    # truncated at T = 10 with min_remaining 5: only starts with 10 - t >= 5.
    np.testing.assert_array_equal(pair_starts(10, 3, 10.0, 5), [0, 3])
    # A terminated episode of an env with a 12-step limit: the rule uses the limit, not the episode's own end.
    np.testing.assert_array_equal(pair_starts(10, 1, 12.0, 5), [0, 1, 2, 3, 4, 5, 6, 7])
    obs = np.arange(7, dtype=np.float32)[:, None]
    acts = np.stack([np.arange(7), -np.arange(7)], axis=1).astype(np.float32)
    ep = Episode(obs, acts, np.ones(7), terminated=False, truncated=True)
    pairs = build_pairs([ep], horizon=2, gamma=0.5, min_remaining=3, time_limit=None)
    np.testing.assert_array_equal(pairs.time, [0, 2, 4])  # 7 - 4 = 3 >= 3; the chunk at 6 is incomplete
    np.testing.assert_array_equal(pairs.chunks[1], [2, -2, 3, -3])  # the executed chunk, flattened step-major
    np.testing.assert_allclose(pairs.returns, discounted_returns(np.ones(7), 0.5)[[0, 2, 4]])
    assert pairs.n_candidates == 3


def test_weighted_spearman_equals_scipy_on_repeated_samples() -> None:
    stats = pytest.importorskip("scipy.stats")
    rng = np.random.default_rng(0)
    q = rng.normal(size=40)
    g = np.round(rng.normal(size=40), 1)  # ties, as sparse rewards give
    w = rng.integers(0, 4, size=40)
    expected = stats.spearmanr(np.repeat(q, w), np.repeat(g, w)).statistic
    assert weighted_spearman(q, g, w[None].astype(float))[0] == pytest.approx(expected, abs=1e-12)
    assert math.isnan(weighted_spearman(q, np.zeros(40), np.ones((1, 40)))[0])  # constant returns


def test_bootstrap_resamples_episodes_not_pairs() -> None:
    """Pairs of an episode share its error: the CI must reflect 40 episodes, not 2000 pairs."""
    rng = np.random.default_rng(1)
    n_eps, per = 40, 50
    episode = np.repeat(np.arange(n_eps), per)
    offsets = rng.normal(size=n_eps)
    g = rng.normal(size=n_eps * per)
    q = g + offsets[episode] + 0.01 * rng.normal(size=n_eps * per)
    table = bootstrap_metrics({"c": q, "same": q.copy()}, g, episode, gaps=[("c", "same")], rng=rng)
    bias = table.estimates["c"]["bias"]
    half = (bias.high - bias.low) / 2
    expected = 1.96 * offsets.std() / math.sqrt(n_eps)
    assert 0.75 * expected < half < 1.25 * expected  # a pair-level bootstrap gives ~1/7 of this
    gap = table.gaps["c - same"]["mse"]
    assert gap.value == gap.low == gap.high == 0.0  # paired resamples: identical critics, no gap at all
    assert table.n_episodes == n_eps and table.n_pairs == n_eps * per


def test_recommendation_rule() -> None:
    rng = np.random.default_rng(2)
    episode = np.repeat(np.arange(30), 20)
    g = rng.normal(size=600) + np.repeat(rng.normal(size=30), 20)
    good = g + 0.1 * rng.normal(size=600)
    pessimistic = g - 3.0 * g.std() + 0.1 * rng.normal(size=600)
    table = bootstrap_metrics(
        {"critic": pessimistic, "reference": good}, g, episode, gaps=[("critic", "reference")], rng=rng
    )
    assert recommend(table, "critic", "reference").verdict == "reset_critic"
    assert recommend(table, "critic").verdict == "critic_mismatched"
    assert recommend(table, "reference").verdict == "critic_calibrated"
    swapped = bootstrap_metrics(
        {"critic": good, "reference": pessimistic}, g, episode, gaps=[("critic", "reference")], rng=rng
    )
    assert recommend(swapped, "critic", "reference").verdict == "keep_critic"
    few = recommend(table, "critic", rule=RecommendationRule(min_episodes=31))
    assert few.verdict == "inconclusive" and "30 episodes" in few.reasons[0]


# ---------------------------------------------------------------------------- toy validation
@pytest.fixture(scope="module")
def toy() -> tuple:
    th.manual_seed(0)
    return toy_validation(VALIDATION_CONFIG, seed=0, n_episodes=200, max_length=200, diagnostic_seed=1)


def test_toy_monte_carlo_error_agrees_with_exact_error(toy) -> None:
    """The diagnostic's Monte-Carlo estimates contain the exact errors from the linear solve in their 95% CIs."""
    validation, _ = toy
    table, exact = validation.table, validation.exact
    for name in ("o2o", "cfp", "warmup"):
        est = table.estimates[name]
        assert est["bias"].contains(exact[name]["bias_vs_q_pi"]), (name, est["bias"], exact[name])
        assert est["mse"].contains(exact[name]["mse_to_returns"]), (name, est["mse"], exact[name])
        # The CI is informative: narrower than a tenth of the bias itself.
        assert est["bias"].high - est["bias"].low < 0.1 * abs(exact[name]["bias_vs_q_pi"])
    for other in ("cfp", "warmup"):
        gap = table.gaps[f"o2o - {other}"]["mse"]
        exact_gap = exact["o2o"]["mse_vs_q_pi"] - exact[other]["mse_vs_q_pi"]
        assert gap.contains(exact_gap), (other, gap, exact_gap)


def test_toy_offline_critic_ranked_more_mismatched(toy) -> None:
    """O2O's offline critic is further from Q^pi_on than CFP's, exactly and by the diagnostic (CI excludes 0)."""
    validation, _ = toy
    exact, table = validation.exact, validation.table
    assert exact["o2o"]["mse_vs_q_pi"] > exact["cfp"]["mse_vs_q_pi"]
    assert validation.rmse_all_edges["o2o"] > validation.rmse_all_edges["cfp"]  # the toy experiment's own metric
    assert table.gaps["o2o - cfp"]["mse"].low > 0
    assert exact["o2o"]["bias_vs_q_pi"] < exact["cfp"]["bias_vs_q_pi"] < 0  # both pessimistic, O2O more
    assert table.gaps["o2o - cfp"]["bias"].high < 0
    assert recommend(table, "o2o", "cfp").verdict == "reset_critic"
    # Against the rule's reference (a fresh critic warmed up on D_off for pi_hat_on) too, as the exact values say.
    assert exact["o2o"]["mse_vs_q_pi"] > exact["warmup"]["mse_vs_q_pi"]
    assert recommend(table, "o2o", "warmup").verdict == "reset_critic"


def test_toy_truncation_rule_removes_tail_bias() -> None:
    """The exact critic (Q^pi itself) looks biased on truncated returns unless the truncation rule is applied."""
    policy = epsilon_greedy_policy(PAPER_MDP, value_iteration(PAPER_MDP), 0.05)  # heads for the +12 terminal
    q_pi = policy_evaluation(PAPER_MDP, policy)
    rng = np.random.default_rng(3)
    kept_all = toy_metrics(PAPER_MDP, policy, {"exact": q_pi}, 300, 3, rng, tail_tol=1.0, n_bootstrap=300)
    tail = exact_errors(PAPER_MDP, policy, q_pi, {"exact": q_pi}, 3, tail_tol=1.0)["exact"]
    assert tail["bias_vs_q_pi"] == pytest.approx(0.0, abs=1e-9)
    assert tail["bias_vs_returns"] > 0.5  # 3-step returns miss the +12 of later successes: Q looks optimistic
    assert kept_all.estimates["exact"]["bias"].contains(tail["bias_vs_returns"])
    assert not kept_all.estimates["exact"]["bias"].contains(0.0)
    ruled = toy_metrics(PAPER_MDP, policy, {"exact": q_pi}, 300, 150, rng, tail_tol=0.05, n_bootstrap=300)
    assert ruled.estimates["exact"]["bias"].contains(0.0)


# ---------------------------------------------------------------------------- SB3 API
@pytest.mark.parametrize("key", sorted(ALGORITHMS))
def test_critic_mismatch_all_variants(key: str) -> None:
    model = ready(tiny_model(key))
    result = critic_mismatch(model, PointEnv(), n_episodes=2, seed=0, min_remaining=0, n_bootstrap=50)
    table = result.table
    n_critics = model.policy.n_critics
    assert set(table.estimates) == {"critic", "critic_target", *(f"critic[{i}]" for i in range(n_critics))}
    assert result.settings["horizon"] == model.horizon and result.settings["q_agg"] == model.q_agg
    assert result.episodes["n"] == 2 and 1 <= table.n_episodes <= 2
    h = model.horizon
    expected_pairs = sum(len(range(0, max(length - h + 1, 0), h)) for length in result.episodes["lengths"])
    assert table.n_pairs == expected_pairs > 0 and np.all(result.pairs["time"] % h == 0)
    assert np.all(np.isfinite(result.pairs["critic"]))
    # Members and aggregate are consistent with q_agg.
    assert table.estimates["critic"]["bias"].value == pytest.approx(
        np.mean([table.estimates[f"critic[{i}]"]["bias"].value for i in range(n_critics)])
    )
    assert result.recommendation.verdict == "inconclusive"  # 2 episodes are too few for the rule
    json.dumps(result.to_dict(include_pairs=True), allow_nan=False)
    assert "critic" in result.summary()


def test_critic_mismatch_values_match_critic_on_rollout() -> None:
    """The diagnostic scores the executed chunks: recompute Q from a replayed rollout with the same seed."""
    from sb3_cfp.diagnostics.mismatch import as_vec_env, rollout

    model = ready(tiny_model("qcfql"))
    result = critic_mismatch(model, PointEnv(), n_episodes=3, seed=5, min_remaining=0, n_bootstrap=20)
    episodes = rollout(model, as_vec_env(PointEnv()), 3, 5)
    pairs = build_pairs(episodes, model.horizon, model.gamma, 0, None)
    with th.no_grad():
        q = model.policy.critic(th.as_tensor(pairs.observations), th.as_tensor(pairs.chunks)).mean(0).numpy()
    np.testing.assert_allclose(result.pairs["critic"], q, rtol=1e-6)
    np.testing.assert_allclose(result.pairs["returns"], pairs.returns)
    for ep in episodes:  # actions are the policy's scaled actions, chunks run from the episode start
        assert np.all(np.abs(ep.actions) <= 1.0)


def test_critic_mismatch_vec_env_runs_the_same_episodes() -> None:
    """A DummyVecEnv runs episodes side by side; episode i is still the one seeded seed + i (not the first to end)."""
    model = ready(tiny_model("qc"))
    one = critic_mismatch(model, PointEnv(max_steps=9), n_episodes=5, seed=0, min_remaining=0, n_bootstrap=20)
    env = DummyVecEnv([lambda: PointEnv(max_steps=9)] * 2)
    two = critic_mismatch(model, env, n_episodes=5, seed=0, min_remaining=0, n_bootstrap=20)
    assert one.episodes["lengths"] == two.episodes["lengths"] and len(one.episodes["lengths"]) == 5
    np.testing.assert_allclose(one.pairs["returns"], two.pairs["returns"], rtol=1e-6)


def test_critic_mismatch_reproducible_and_leaves_rng_alone() -> None:
    model = ready(tiny_model("fql"))
    np.random.seed(11)
    th.manual_seed(11)
    before_np, before_th = np.random.random(), th.rand(1).item()
    np.random.seed(11)
    th.manual_seed(11)
    a = critic_mismatch(model, PointEnv(), n_episodes=3, seed=4, min_remaining=0, n_bootstrap=30, reference_steps=3)
    assert (np.random.random(), th.rand(1).item()) == (before_np, before_th)
    b = critic_mismatch(model, PointEnv(), n_episodes=3, seed=4, min_remaining=0, n_bootstrap=30, reference_steps=3)
    assert a.to_dict() == b.to_dict()
    assert "reference" in a.table.estimates and "critic - reference" in a.table.gaps
    assert model.policy.critic is model.critic  # the reference was trained on a copy


def test_critic_mismatch_bad_input() -> None:
    cfp = tiny_model("fql_cfp")
    cfp.pretrain_bc()
    with pytest.raises(ValueError, match="no critic yet"):
        critic_mismatch(cfp, PointEnv(), n_episodes=2, min_remaining=0)
    o2o = ready(tiny_model("fql"))
    with pytest.raises(ValueError, match="n_episodes must be an integer >= 1"):
        critic_mismatch(o2o, PointEnv(), n_episodes=0, min_remaining=0)
    with pytest.raises(ValueError, match="action space .* does not match"):
        critic_mismatch(o2o, PointEnv(action_high=2.0), n_episodes=2, min_remaining=0)
    with pytest.raises(ValueError, match="no usable pairs"):  # a 30-step limit is short for gamma = 0.99
        critic_mismatch(o2o, PointEnv(), n_episodes=2)
    with pytest.raises(ValueError, match="untrained critic"):
        critic_mismatch(tiny_model("qc"), PointEnv(), n_episodes=2, min_remaining=0)


def test_critic_mismatch_without_offline_data_fails_before_the_rollouts(monkeypatch: pytest.MonkeyPatch) -> None:
    import sb3_cfp.diagnostics.mismatch as mismatch

    o2o = ready(tiny_model("fql"))

    def no_data() -> None:
        raise ValueError("FQL needs offline data")

    monkeypatch.setattr(o2o, "ensure_offline_data", no_data)
    monkeypatch.setattr(mismatch, "rollout", lambda *args, **kwargs: pytest.fail("rolled out before the check"))
    with pytest.raises(ValueError, match="the reference critic needs the model's offline data: FQL needs"):
        critic_mismatch(o2o, PointEnv(), n_episodes=2, min_remaining=0, reference_steps=3)


# ---------------------------------------------------------------------------- CLI
@pytest.fixture
def point_env_id() -> str:
    env_id = "DiagnosticsPoint-v0"
    if env_id not in gym.registry:
        gym.register(env_id, entry_point=PointEnv)
    return env_id


def test_cli_writes_json_and_png(tmp_path, point_env_id, capsys, monkeypatch) -> None:
    figures = record_saved_figures(monkeypatch)
    model = ready(tiny_model("fql"))
    path = tmp_path / "fql.zip"
    model.save(path)
    out = tmp_path / "diag"
    args = ["critic-mismatch", str(path), "--env", point_env_id, "--eval-episodes", "3", "--seed", "1"]
    rc = main([*args, "--out", str(out), "--min-remaining", "0", "--n-bootstrap", "50"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "critic mismatch of FQL" in printed and "verdict" in printed
    record = json.loads((out / "critic_mismatch.json").read_text())
    assert record["settings"]["algorithm"] == "FQL" and record["settings"]["env"] == point_env_id
    assert record["metrics"]["n_episodes"] >= 1 and "critic" in record["metrics"]["critics"]
    assert (out / "critic_mismatch.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert_readable(figures, 1)
    # With a reference critic: the offline data come from --dataset (in-memory datasets are not saved).
    data_path = tmp_path / "point.npz"
    make_dataset(4).save_npz(data_path)
    ref = tmp_path / "diag_ref"
    rc = main([*args, "--out", str(ref), "--min-remaining", "0", "--reference-steps", "5", "--dataset", str(data_path)])
    assert rc == 0
    record = json.loads((ref / "critic_mismatch.json").read_text())
    assert "reference" in record["metrics"]["critics"] and record["recommendation"]["basis"] == "reference"
    assert "critic - reference" in record["metrics"]["gaps"] and record["settings"]["reference_steps"] == 5


def test_cli_reference_critic_defaults_to_the_dataset_of_the_env(tmp_path, point_env_id) -> None:
    """A model whose env was built by its runner (an env object, no env id, no dataset name) names no dataset once
    saved: ``--reference-steps`` then loads the dataset of ``--env``."""
    from sb3_cfp.datasets.registry import DatasetSource, register_source

    register_source(DatasetSource("diagnostics-point", lambda n: n == point_env_id, "helpers:point_dataset", "x"))
    model = ready(tiny_model("fql", env=gym.make(point_env_id), dataset=None))
    assert model.env_id is None and model.offline_data.name is None
    model.save(tmp_path / "fql.zip")
    out = tmp_path / "ref"
    args = ["critic-mismatch", str(tmp_path / "fql.zip"), "--env", point_env_id, "--eval-episodes", "2"]
    assert main([*args, "--min-remaining", "0", "--reference-steps", "3", "--out", str(out)]) == 0
    record = json.loads((out / "critic_mismatch.json").read_text())
    assert record["recommendation"]["basis"] == "reference" and record["settings"]["reference_steps"] == 3


def test_cli_bad_input(tmp_path, point_env_id, capsys) -> None:
    assert main(["critic-mismatch", str(tmp_path / "missing.zip"), "--env", point_env_id]) == 2
    assert "does not exist" in capsys.readouterr().err
    cfp = tiny_model("qcfql_cfp")
    cfp.pretrain_bc()
    cfp.save(tmp_path / "cfp.zip")
    rc = main(["critic-mismatch", str(tmp_path / "cfp.zip"), "--env", point_env_id, "--min-remaining", "0"])
    assert rc == 2 and "no critic yet" in capsys.readouterr().err
    assert main(["critic-mismatch", str(tmp_path / "cfp.zip"), "--env", "NoSuchEnv-v9"]) == 2
    assert main(["critic-mismatch", str(tmp_path / "cfp.zip"), "--env", point_env_id, "--algo", "qcfql"]) == 2
    assert "saved by QCFQL_CFP, not QCFQL" in capsys.readouterr().err


# ---------------------------------------------------------------------------- callback
def test_callback_scores_buffer_episodes() -> None:
    """With no online update yet the critic is fixed: the callback's values equal the critic on the buffer rows."""
    env = DummyVecEnv([lambda: PointEnv(max_steps=8), lambda: PointEnv(max_steps=11)])
    model = ready(tiny_model("qcfql", env=env, learning_starts=10_000))
    callback = CriticMismatchCallback(log_freq=20, max_steps=200, window_episodes=50, min_remaining=0, n_bootstrap=50)
    model.learn(60, callback=callback)
    buf = model.replay_buffer
    n_done = int(buf.dones[: buf.pos].sum())
    assert len(callback.episodes) == n_done > 0
    assert callback.history and callback.history[-1]["timesteps"] == 60
    h = model.horizon
    # Rebuild every episode from the buffer rows and pair it one-to-one with the callback's episodes.
    rebuilt = []
    for col in range(env.num_envs):
        start = 0
        for end in np.flatnonzero(buf.dones[: buf.pos, col] > 0.5):
            rows = np.arange(start, end + 1)
            starts = np.arange(0, len(rows) - h + 1, h)
            obs = th.as_tensor(buf.observations[rows[starts], col])
            chunks = th.as_tensor(np.stack([buf.actions[rows[s : s + h], col].reshape(-1) for s in starts]))
            with th.no_grad():
                q = model.policy.critic(obs, chunks).mean(0).numpy()
            rebuilt.append((q, discounted_returns(buf.rewards[rows, col], model.gamma)[starts]))
            start = end + 1
    assert len(rebuilt) == len(callback.episodes)
    for ep in callback.episodes:
        hits = [
            i
            for i, (q, g) in enumerate(rebuilt)
            if q.shape == ep.critic.shape and np.allclose(q, ep.critic, rtol=1e-5) and np.allclose(g, ep.returns)
        ]
        assert len(hits) == 1
        rebuilt.pop(hits[0])
    last = callback.history[-1]
    assert last["critics"]["critic"]["bias"]["value"] is not None


def test_callback_logs_keys_and_stops_at_max_steps(tmp_path) -> None:
    import csv

    from stable_baselines3.common.logger import configure

    model = ready(tiny_model("fql", env=PointEnv(max_steps=6)))
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = CriticMismatchCallback(log_freq=10, max_steps=30, min_remaining=0, n_bootstrap=20)
    model.learn(50, callback=callback, log_interval=1)
    assert [h["timesteps"] for h in callback.history] == [10, 20, 30]
    with open(tmp_path / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    for prefix in ("critic", "target"):
        for metric in ("bias", "rmse", "spearman"):
            assert f"diagnostics/{prefix}_{metric}" in rows[0]
    logged = [float(r["diagnostics/critic_bias"]) for r in rows if r["diagnostics/critic_bias"] not in ("", "nan")]
    assert logged and logged[0] == pytest.approx(callback.history[0]["critics"]["critic"]["bias"]["value"])
    with pytest.raises(ValueError, match="log_freq"):
        CriticMismatchCallback(log_freq=0)


def test_callback_with_cfp_phases_inside_learn() -> None:
    """The warm-up callback runs first inside ``learn()``, so the critic exists when this callback starts."""
    model = tiny_model("qc_cfp", env=PointEnv(max_steps=5))
    callback = CriticMismatchCallback(log_freq=10, max_steps=20, min_remaining=0, n_bootstrap=20)
    model.learn(20, callback=callback)
    assert model.critic_reset_done and [h["timesteps"] for h in callback.history] == [10, 20]


def _episodes(n_episodes: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lengths = rng.integers(5, 30, size=n_episodes)
    episode = np.repeat(np.arange(n_episodes), lengths)
    g = rng.normal(size=episode.size) + 0.5 * np.repeat(rng.normal(size=n_episodes), lengths)
    return episode, g, g + rng.normal(0.2, 0.8, size=episode.size)


def test_episode_bootstrap_matches_a_direct_resampling() -> None:
    """Percentile CIs against a loop over materialised resamples of episodes (numpy means, scipy's spearmanr),
    with other random draws: equal within Monte-Carlo error."""
    from scipy import stats

    from sb3_cfp.diagnostics.core import bootstrap_metrics

    rng = np.random.default_rng(0)
    episode, g, q = _episodes(30, rng)
    table = bootstrap_metrics({"q": q}, g, episode, n_bootstrap=2000, rng=np.random.default_rng(1),
                              interval="percentile")  # fmt: skip
    by_episode = [np.flatnonzero(episode == e) for e in range(30)]
    draws = {"bias": [], "spearman": []}
    for _ in range(2000):
        rows = np.concatenate([by_episode[e] for e in rng.integers(0, 30, size=30)])
        draws["bias"].append(np.mean(q[rows] - g[rows]))
        draws["spearman"].append(stats.spearmanr(q[rows], g[rows]).statistic)
    for metric, values in draws.items():
        estimate = table.estimates["q"][metric]
        low, high = np.percentile(values, [2.5, 97.5])
        width = high - low
        assert abs(estimate.low - low) < 0.1 * width and abs(estimate.high - high) < 0.1 * width, metric


def test_bca_and_percentile_agree_for_a_symmetric_statistic() -> None:
    from sb3_cfp.diagnostics.core import bootstrap_metrics

    episode, g, q = _episodes(60, np.random.default_rng(2))
    bca, pct = (bootstrap_metrics({"q": q}, g, episode, n_bootstrap=2000, rng=np.random.default_rng(3), interval=i)
                for i in ("bca", "percentile"))  # fmt: skip
    b, p = bca.estimates["q"]["bias"], pct.estimates["q"]["bias"]
    assert b.contains(b.value) and abs(b.low - p.low) < 0.1 * (p.high - p.low)
    with pytest.raises(ValueError, match="interval must be one of"):
        bootstrap_metrics({"q": q}, g, episode, interval="studentized")


def test_spearman_undefined_on_some_resamples_still_gets_an_interval() -> None:
    """Sparse returns: some resamples hold no success, so their returns are constant and Spearman is undefined
    there; the interval comes from the resamples that define it."""
    from sb3_cfp.diagnostics.core import bootstrap_metrics

    rng = np.random.default_rng(4)
    episode = np.repeat(np.arange(12), 10)
    g = np.zeros(episode.size)
    g[episode == 3] = np.linspace(1.0, 0.5, 10)  # one successful episode of twelve
    q = g + rng.normal(0, 0.1, size=g.size)
    estimate = bootstrap_metrics({"q": q}, g, episode, n_bootstrap=500, rng=rng).estimates["q"]["spearman"]
    assert np.isfinite(estimate.low) and np.isfinite(estimate.high) and estimate.low <= estimate.high


@pytest.mark.slow
def test_toy_ci_coverage() -> None:
    """Over 200 independent rollout sets of 200 episodes, the 95% CIs contain the exact values >= 85% of the time."""
    from sb3_cfp.diagnostics.toy import coverage
    from sb3_cfp.toy.experiment import run_seed

    th.manual_seed(0)
    result = run_seed(VALIDATION_CONFIG, 0)
    critics = {"o2o": result.o2o.q, "cfp": result.cfp.q}
    cov = coverage(PAPER_MDP, result.pi_hat_on, result.q_pi_on, critics, 200, 200, 200, seed=3, n_bootstrap=500)
    assert min(cov.values()) >= 0.85, cov  # measured 0.89-0.97 (docs/diagnostics.md); pair resampling gives ~0.4


@pytest.mark.slow
def test_critic_mismatch_on_ogbench(ogbench_data_dir) -> None:
    """The real-env path: an OGBench singletask env (500-step limit from its spec, success terminates)."""
    from sb3_cfp import FQL

    env_id = "cube-double-play-singletask-task2-v0"
    model = FQL(
        "MlpPolicy", env_id, dataset_kwargs={"dataset_dir": str(ogbench_data_dir)}, offline_steps=5, **TINY
    ).pretrain()
    result = critic_mismatch(model, env_id, n_episodes=2, seed=0, n_bootstrap=50, reference_steps=5)
    assert result.settings["time_limit"] == 500 and result.settings["min_remaining"] == 299
    assert np.all(result.pairs["time"] <= 500 - 299)  # the truncation rule, from the spec's time limit
    assert result.all_pairs is not None and result.all_pairs.n_pairs > result.table.n_pairs
    assert "reference" in result.table.estimates


# ---------------------------------------------------------------------------- keep or reset the critic
@pytest.mark.parametrize("key", ["fql", "qcfql"])
def test_compare_critic_reset(tmp_path, key: str) -> None:
    from sb3_cfp.diagnostics.reset import compare_critic_reset

    model = ready(tiny_model(key, seed=2))
    path = tmp_path / f"{key}.zip"
    model.save(path)
    data_path = tmp_path / "point.npz"
    make_dataset(4).save_npz(data_path)
    result = compare_critic_reset(
        path, PointEnv(), warmup_steps=5, n_episodes=4, seed=3, min_remaining=0, n_bootstrap=30, dataset=str(data_path)
    )
    assert result.settings["reset_class"] == f"{type(model).__name__}_CFP"
    assert result.kept["offline_updates"] == 6 and result.kept["warmup_updates"] == 0
    assert result.reset["offline_updates"] == 6 and result.reset["warmup_updates"] == 5
    kept, reset = result.mismatch["kept"], result.mismatch["reset"]
    assert reset.settings["algorithm"] == f"{type(model).__name__}_CFP" and result.reset["episodes"] == 4
    # the kept row is the saved critic, measured as critic_mismatch measures it
    direct = critic_mismatch(ALGORITHMS[key].load(path), PointEnv(), n_episodes=4, seed=3, min_remaining=0)
    np.testing.assert_allclose(kept.pairs["critic"], direct.pairs["critic"], rtol=1e-6)
    assert result.kept["q_mean_visited"] == pytest.approx(float(direct.pairs["critic"].mean()), rel=1e-6)
    # the reset row has another critic (fresh, warmed up) on the same start states
    assert not np.allclose(result.reset["q_mean_visited"], result.kept["q_mean_visited"])
    for row in (result.kept, result.reset):
        rate = row["success_rate"]
        assert rate is not None and row["success_ci95"][0] <= rate <= row["success_ci95"][1]
    text = result.summary()
    assert "kept" in text and "reset" in text and "from_pretrained" in text
    saved = json.loads(result.save_json(tmp_path / "r.json").read_text())
    assert saved["warmup_wall_s"] >= 0.0 and saved["settings"]["warmup_steps"] == 5


def test_reset_critic_cli(tmp_path, point_env_id, capsys) -> None:
    model = ready(tiny_model("fql"))
    path = tmp_path / "fql.zip"
    model.save(path)
    data_path = tmp_path / "point.npz"
    make_dataset(4).save_npz(data_path)
    out = tmp_path / "reset"
    common = ["--env", point_env_id, "--eval-episodes", "3", "--min-remaining", "0", "--n-bootstrap", "20"]
    args = ["reset-critic", str(path), "--warmup-steps", "4", "--dataset", str(data_path), "--out", str(out)]
    rc = main([*args, *common])
    assert rc == 0
    assert "kept" in capsys.readouterr().out
    record = json.loads((out / "critic_reset.json").read_text())
    assert record["settings"]["reset_class"] == "FQL_CFP" and record["settings"]["warmup_steps"] == 4
    cfp = tiny_model("fql_cfp")
    cfp.pretrain_bc()
    cfp.save(tmp_path / "cfp.zip")
    rc = main(["reset-critic", str(tmp_path / "cfp.zip"), "--warmup-steps", "4", *common])
    assert rc == 2 and "no critic yet" in capsys.readouterr().err
    assert main(["reset-critic", str(tmp_path / "nope.zip"), "--warmup-steps", "4", *common]) == 2
    assert "does not exist" in capsys.readouterr().err
