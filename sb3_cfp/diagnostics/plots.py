"""The diagnostic's figure: Q against the Monte-Carlo return, and the critic's bias over the episode's steps.

matplotlib with the Agg backend only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sb3_cfp.common.figures import save_figure  # noqa: E402
from sb3_cfp.diagnostics.core import MetricTable, Recommendation, bias_by_time  # noqa: E402

COLORS = {"critic": "#d95f02", "critic_target": "#7570b3", "reference": "#1b9e77"}


class MismatchFigureData(Protocol):
    """What the figure reads of a :class:`~sb3_cfp.diagnostics.mismatch.CriticMismatchResult` (named by its fields
    here, so that this module does not import the one that calls it)."""

    settings: dict[str, Any]
    table: MetricTable
    recommendation: Recommendation
    pairs: dict[str, np.ndarray]


def plot_result(result: MismatchFigureData, path: Path) -> Path:
    """Left: each critic's Q against the return G on the same pairs (the diagonal is a calibrated critic).
    Right: mean ``Q - G`` over bins of the chunk start step.

    :param result: the diagnostic's result (needs its per-pair arrays)
    :param path: PNG file to write
    :return: the path
    """
    pairs = result.pairs
    g = np.asarray(pairs["returns"])
    names = [n for n in COLORS if n in pairs]
    fig, (ax_scatter, ax_time) = plt.subplots(1, 2, figsize=(11, 4.5))
    for name in names:
        q = np.asarray(pairs[name])
        est = result.table.estimates[name]
        label = f"{name}: bias {est['bias'].value:.3g}, Spearman {est['spearman'].value:.2f}"
        ax_scatter.scatter(g, q, s=6, alpha=0.5, color=COLORS[name], label=label)
        curve = bias_by_time(q, g, pairs["time"])
        ax_time.plot(curve["t"], curve["bias"], marker="o", ms=3, color=COLORS[name], label=name)
    lo = float(min(g.min(), *(np.min(pairs[n]) for n in names)))
    hi = float(max(g.max(), *(np.max(pairs[n]) for n in names)))
    ax_scatter.plot([lo, hi], [lo, hi], color="black", lw=0.8, ls="--", label="Q = G")
    ax_scatter.set_xlabel("Monte-Carlo return G")
    ax_scatter.set_ylabel("critic Q")
    ax_scatter.legend(loc="best")
    ax_time.axhline(0.0, color="black", lw=0.8, ls="--")
    ax_time.set_xlabel("chunk start step in the episode")
    ax_time.set_ylabel("mean Q - G")
    ax_time.legend(loc="best")
    s = result.settings
    fig.suptitle(
        f"{s['algorithm']} ({s['phase']}) on {s['env']}: {result.table.n_episodes} episodes, "
        f"{result.table.n_pairs} pairs; verdict {result.recommendation.verdict}",
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path)
    plt.close(fig)
    return path
