"""Keep the offline critic or start afresh? One saved model, measured both ways on the same start states.

:func:`compare_critic_reset` answers the paper's question for a user's own checkpoint before any online step is
spent. From a model saved with a trained critic (typically an O2O model after ``pretrain()``) it measures:

- **kept**: the model as saved, i.e. conventional O2O fine-tuning would start from this actor and critic;
- **reset**: the CFP route from the same file (:meth:`~sb3_cfp.common.base.FlowOffPolicyAlgorithm.from_pretrained`):
  the saved actor, a fresh critic, and the warm-up of actor + critic updates on the offline data.

For each it rolls the policy out on the same env seeds (:func:`~sb3_cfp.diagnostics.critic_mismatch`) and reports
the success rate with a 95% Wilson interval, the mean undiscounted return, the critic's mean Q on the visited
pairs next to the mean Monte-Carlo return of those pairs (the calibrated counterpart of the paper's Q-mean curves),
and the critic-mismatch metrics (bias, RMSE, Spearman) with their bootstrap CIs. It does not fine-tune online:
which route fine-tunes better is the study's question (``docs/results.md``); this tells where each one starts.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Any

import gymnasium as gym

from sb3_cfp.common.stats import wilson_interval
from sb3_cfp.diagnostics.mismatch import CRITIC, CriticMismatchResult, critic_mismatch


def start_summary(result: CriticMismatchResult, model: Any) -> dict[str, Any]:
    """Where fine-tuning would start: success, return, mean Q vs mean return on the visited pairs, mismatch.

    :param result: a critic-mismatch measurement
    :param model: the model it measured
    """
    episodes = result.episodes
    n = int(episodes["n"])
    rate = episodes.get("success_rate")
    critic = result.table.estimates[CRITIC]
    row: dict[str, Any] = {
        "phase": result.settings["phase"],
        "algorithm": result.settings["algorithm"],
        "offline_updates": int(model.offline_updates),
        "warmup_updates": int(model.warmup_updates),
        "episodes": n,
        "success_rate": rate,
        "success_ci95": None if rate is None else list(wilson_interval(round(rate * n), n)),
        "return_mean": episodes["return_mean"],
        "q_mean_visited": float(result.pairs[CRITIC].mean()),
        "return_mean_visited": float(result.pairs["returns"].mean()),
        "pairs": result.table.n_pairs,
    }
    for metric in ("bias", "rmse", "spearman"):
        row[metric] = critic[metric].to_dict()
    return row


@dataclasses.dataclass
class CriticResetComparison:
    """What :func:`compare_critic_reset` measured.

    :param settings: file, env, episodes, seed, warm-up settings
    :param kept: :func:`start_summary` of the saved model
    :param reset: :func:`start_summary` after ``from_pretrained`` and the warm-up
    :param warmup_wall_s: seconds the warm-up took
    :param mismatch: the two full critic-mismatch results (``kept``, ``reset``)
    """

    settings: dict[str, Any]
    kept: dict[str, Any]
    reset: dict[str, Any]
    warmup_wall_s: float
    mismatch: dict[str, CriticMismatchResult]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready view (with both critic-mismatch results)."""
        return {
            "settings": self.settings,
            "kept": self.kept,
            "reset": self.reset,
            "warmup_wall_s": self.warmup_wall_s,
            "mismatch": {name: result.to_dict() for name, result in self.mismatch.items()},
        }

    def save_json(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` to ``path`` (folders created).

        :param path: output file
        """
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=1) + "\n")
        return path

    def summary(self) -> str:
        """A two-row text table: kept vs reset."""

        def est(e: dict[str, Any]) -> str:
            if e["low"] is None or not math.isfinite(e["low"]):
                return f"{e['value']:.3g}"
            return f"{e['value']:.3g} [{e['low']:.3g}, {e['high']:.3g}]"

        s = self.settings
        lines = [
            f"{s['model']} on {s['env']}: {s['episodes']} episodes per row, env seed {s['seed']} (the same start "
            f"states in both rows); reset = {s['reset_class']}.from_pretrained + {s['warmup_steps']} warm-up updates "
            f"(Q-loss {'on' if s['warmup_q_loss'] else 'off'}, {self.warmup_wall_s:.0f} s)",
            "",
            f"{'critic':<8}{'success [95% CI]':>24}{'mean Q (visited)':>18}{'mean G (visited)':>18}"
            f"{'bias (Q - G)':>26}{'RMSE to G':>26}{'Spearman':>26}",
        ]
        for name, row in (("kept", self.kept), ("reset", self.reset)):
            rate = row["success_rate"]
            low, high = row["success_ci95"] or (0.0, 1.0)
            success = "n/a" if rate is None else f"{rate:.2f} [{low:.2f}, {high:.2f}]"
            lines.append(
                f"{name:<8}{success:>24}{row['q_mean_visited']:>18.4g}{row['return_mean_visited']:>18.4g}"
                f"{est(row['bias']):>26}{est(row['rmse']):>26}{est(row['spearman']):>26}"
            )
        return "\n".join(lines)


def compare_critic_reset(
    path: str | Path,
    env: gym.Env | str,
    warmup_steps: int,
    n_episodes: int = 20,
    seed: int = 0,
    warmup_q_loss: bool | None = None,
    tail_tol: float = 0.05,
    min_remaining: int | None = None,
    n_bootstrap: int = 1000,
    device: str = "auto",
    **load_kwargs: Any,
) -> CriticResetComparison:
    """Measure a saved model as it is (kept critic) and after the CFP route from the same file (fresh critic).

    :param path: a model saved with a trained critic (an O2O model after ``pretrain()``, or any model online)
    :param env: the env the model acts in (an env id, or an Env that both routes roll out in turn)
    :param warmup_steps: warm-up updates of the reset route (the CFP default is 10k; the paper's table of warm-up
        steps per task)
    :param n_episodes: episodes per route (>= 1)
    :param seed: env, policy-noise and bootstrap seed; also the reset model's seed
    :param warmup_q_loss: keep the actor's Q-loss during the warm-up (default: True)
    :param tail_tol: truncation rule of :func:`~sb3_cfp.diagnostics.critic_mismatch`
    :param min_remaining: the same rule in steps (overrides ``tail_tol``)
    :param n_bootstrap: episode resamples of the CIs
    :param device: torch device
    :param load_kwargs: passed to loading, e.g. ``dataset=...`` (the warm-up needs the offline data)
    :raises ValueError: a file that is not an sb3-cfp model, a model without a critic, an env whose spaces differ
    """
    import sb3_cfp
    from sb3_cfp import registry
    from sb3_cfp.common.checkpoints import checkpoint_class_name

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {str(path)!r} does not exist")
    saved = checkpoint_class_name(path)
    entry = registry.entry_of_class(saved)
    if entry is None:
        raise ValueError(f"{str(path)!r} was saved by {saved}, not by an sb3-cfp algorithm")
    reset_cls = registry.algorithm_class(registry.sibling(entry.key, "cfp").key)
    kept_model = sb3_cfp.load(path, device=device, **load_kwargs)
    measure = dict(n_episodes=n_episodes, seed=seed, tail_tol=tail_tol, min_remaining=min_remaining)
    kept = critic_mismatch(kept_model, env, n_bootstrap=n_bootstrap, **measure)
    reset_model = reset_cls.from_pretrained(
        path, warmup_steps=warmup_steps, warmup_q_loss=warmup_q_loss, device=device, seed=seed, **load_kwargs
    )
    start = time.perf_counter()
    reset_model.reset_critic_and_warmup()
    warmup_wall_s = time.perf_counter() - start
    reset = critic_mismatch(reset_model, env, n_bootstrap=n_bootstrap, **measure)
    settings = {
        "model": saved,
        "path": str(path),
        "env": kept.settings["env"],
        "episodes": int(n_episodes),
        "seed": int(seed),
        "reset_class": reset_cls.__name__,
        "warmup_steps": int(reset_model.warmup_steps),
        "warmup_q_loss": bool(reset_model.warmup_q_loss),
    }
    return CriticResetComparison(
        settings=settings,
        kept=start_summary(kept, kept_model),
        reset=start_summary(reset, reset_model),
        warmup_wall_s=warmup_wall_s,
        mismatch={"kept": kept, "reset": reset},
    )
