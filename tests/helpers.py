"""Shared test helpers: a tiny point-mass env, an offline dataset for it, tiny models of every variant, and synthetic
results directories."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from gymnasium import spaces

from sb3_cfp import ALGORITHMS
from sb3_cfp.common.atomic import write_json
from sb3_cfp.datasets import OfflineDataset
from sb3_cfp.experiments.grid import load_grid
from sb3_cfp.experiments.store import StatusFile, claim, run_dir


class PointEnv(gym.Env):
    """2-D point that must reach a goal; success terminates; 30-step time limit via ``max_steps``."""

    metadata = {"render_modes": []}

    def __init__(self, max_steps: int = 30, action_high: float = 1.0) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (4,), np.float32)
        self.action_space = spaces.Box(-action_high, action_high, (2,), np.float32)
        self.max_steps = max_steps
        self._t = 0
        self._pos = np.zeros(2)
        self._goal = np.zeros(2)

    def _obs(self) -> np.ndarray:
        return np.concatenate([self._pos, self._goal]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):  # type: ignore[override]
        super().reset(seed=seed)
        self._pos = self.np_random.uniform(-1, 1, 2)
        self._goal = self.np_random.uniform(-1, 1, 2)
        self._t = 0
        return self._obs(), {}

    def step(self, action):  # type: ignore[override]
        a = np.clip(np.asarray(action, dtype=np.float64), self.action_space.low, self.action_space.high)
        self._pos = self._pos + 0.2 * a / self.action_space.high
        self._t += 1
        dist = float(np.linalg.norm(self._pos - self._goal))
        success = dist < 0.2
        reward = 0.0 if success else -1.0
        truncated = self._t >= self.max_steps and not success
        return self._obs(), reward, success, truncated, {"is_success": success}


def make_dataset(num_episodes: int = 20, seed: int = 0, max_steps: int = 30, noise: float = 0.3) -> OfflineDataset:
    """Noisy-expert trajectories of :class:`PointEnv` with OGBench-like fields."""
    env = PointEnv(max_steps=max_steps)
    rng = np.random.default_rng(seed)
    rows: dict[str, list] = {k: [] for k in ("observations", "actions", "rewards", "next_observations")}
    terminals, masks = [], []
    for ep in range(num_episodes):
        obs, _ = env.reset(seed=seed * 1000 + ep)
        done = False
        while not done:
            direction = obs[2:] - obs[:2]
            action = np.clip(direction / (np.linalg.norm(direction) + 1e-6) + noise * rng.normal(size=2), -1, 1)
            next_obs, reward, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            for key, value in zip(rows, (obs, action, reward, next_obs)):
                rows[key].append(value)
            terminals.append(float(done))
            masks.append(0.0 if terminated else 1.0)
            obs = next_obs
    return OfflineDataset(
        observations=np.asarray(rows["observations"], np.float32),
        actions=np.asarray(rows["actions"], np.float32),
        rewards=np.asarray(rows["rewards"], np.float32),
        next_observations=np.asarray(rows["next_observations"], np.float32),
        terminals=np.asarray(terminals, np.float32),
        masks=np.asarray(masks, np.float32),
        name="point-noisy-expert",
    )


TINY = dict(batch_size=16, policy_kwargs=dict(net_arch=[16, 16]), seed=0, phase_log_interval=5)
"""Settings that make every variant run in milliseconds per update."""


def point_dataset(name: str, **kwargs: Any) -> OfflineDataset:
    """A dataset loader for :class:`PointEnv` ids (tests register it as a dataset source): 4 episodes."""
    return make_dataset(4)


def make_model(key: str, env=None, offline_steps: int = 6, warmup_steps: int = 4, **kwargs):
    """A tiny model of variant ``key`` on :class:`PointEnv` with a 4-episode dataset (chunked variants: h = 3)."""
    cls = ALGORITHMS[key]
    if cls.paradigm == "cfp":
        kwargs.setdefault("warmup_steps", warmup_steps)
    if key.startswith("qc") and not key.startswith("qcfql"):
        kwargs.setdefault("num_samples", 4)
    if key != "fql" and key != "fql_cfp":
        kwargs.setdefault("horizon", 3)
    kwargs.setdefault("dataset", make_dataset(4))
    return cls(
        "MlpPolicy",
        env if env is not None else PointEnv(),
        offline_steps=offline_steps,
        **{**TINY, **kwargs},
    )


REPO = Path(__file__).resolve().parents[1]
CONFIG_DIR = REPO / "sb3_cfp" / "zoo_configs"


def offline_batch(model: Any, n: int = 16) -> Any:
    """``n`` offline samples of ``model``'s dataset (numpy seeded 0 first: the same batch every time)."""
    model.ensure_offline_data()
    np.random.seed(0)
    return model.replay_buffer.sample(n, source="offline")


def read_zoo_yaml(algo: str) -> dict[str, Any]:
    """``zoo_configs/<algo>.yml`` as RL Zoo reads it."""
    with open(CONFIG_DIR / f"{algo}.yml") as f:
        return yaml.safe_load(f)


def zoo_policy_kwargs(value: Any) -> dict[str, Any]:
    """RL Zoo evaluates a string ``policy_kwargs``; these only use ``dict(...)`` with literals."""
    if isinstance(value, dict):
        return value
    call = ast.parse(value, mode="eval").body
    assert isinstance(call, ast.Call) and getattr(call.func, "id", None) == "dict", value
    return {kw.arg: ast.literal_eval(kw.value) for kw in call.keywords}


def record_saved_figures(monkeypatch: Any) -> list[dict[str, Any]]:
    """From now on in the test, note each saved matplotlib figure's resolution, width in pixels and smallest font.

    :param monkeypatch: pytest's fixture (the recording ends with the test)
    :return: the list the notes are appended to (``dpi``, ``width_px``, ``height_px``, ``min_font_pt``, ``titles``)
    """
    import matplotlib.figure
    import matplotlib.text

    saved: list[dict[str, Any]] = []
    original = matplotlib.figure.Figure.savefig

    def savefig(fig: Any, *args: Any, **kwargs: Any) -> Any:
        dpi = kwargs.get("dpi") or fig.dpi
        texts = [t for t in fig.findobj(matplotlib.text.Text) if t.get_visible() and t.get_text().strip()]
        width, height = fig.get_size_inches()
        saved.append(
            {"dpi": dpi, "width_px": width * dpi, "height_px": height * dpi,
             "min_font_pt": min(t.get_fontsize() for t in texts), "titles": [ax.get_title() for ax in fig.axes]}
        )  # fmt: skip
        return original(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    return saved


def assert_readable(saved: list[dict[str, Any]], count: int) -> None:
    """``count`` figures were saved, each at >= 150 dpi, >= 900 px wide, with no text under 10 pt."""
    from sb3_cfp.common.figures import DPI, MIN_FONT_PT

    assert len(saved) == count, saved
    for figure in saved:
        assert figure["dpi"] >= DPI >= 150 and figure["width_px"] >= 900, figure
        assert figure["min_font_pt"] >= MIN_FONT_PT >= 10, figure


# ------------------------------------------------------------------ synthetic results directories (no training)
TASKS = [f"cube-double-play-singletask-task{i}-v0" for i in (1, 2, 3)]
STEPS = [0, 100, 200]


def fake_results(
    root: Path,
    seeds: list[int],
    rng: np.random.Generator,
    skip: tuple[str, ...] = (),
    steps: list[int] = STEPS,
    algorithm_overrides: dict | None = None,
) -> dict:
    """A results directory of 2 algorithms x 3 tasks x seeds with random success rates; returns them by run id.
    ``steps``: the online steps of the evaluations (``[0, 1]``: an offline-only control); ``algorithm_overrides``:
    the grid's (a list of values makes a setting per value, as in an ablation grid)."""
    spec = {"name": "fake", "algorithms": ["fql", "fql_cfp"], "envs": TASKS, "seeds": seeds}
    grid = load_grid({**spec, "algorithm_overrides": algorithm_overrides} if algorithm_overrides else spec)
    claim(root, grid)
    truth = {}
    for run in grid.runs:
        if run.run_id in skip:
            continue
        rates = rng.integers(0, 11, size=1 + len(steps) + (run.paradigm == "cfp")) / 10
        phases = ["offline"] + (["warmup"] if run.paradigm == "cfp" else []) + ["online"] * (len(steps) - 1)
        at = [0] * (len(phases) - len(steps) + 1) + steps[1:]
        evaluations = [
            {"phase": p, "online_steps": s, "success_rate": float(r), "return_mean": float(-100 * (1 - r))}
            for p, s, r in zip(phases, at, rates)
        ]
        folder = run_dir(root, run)
        folder.mkdir(parents=True)
        record = {
            "status": "done",
            "algo": run.algo,
            "env_id": run.env_id,
            "seed": run.seed,
            "setting_label": run.setting_label,
            "pretrain_key": run.pretrain_key,
            "evaluations": evaluations,
            "compute": {"offline": {"wall_s": 2.0, "updates": 10, "computed_in": "this run"}},
        }
        write_json(folder / "evaluations.json", record)
        status = StatusFile(folder / "status.json", run.config_hash)
        status.start()
        status.finish()
        truth[run.run_id] = record
    return truth
