"""Figures of the toy example: RMSE curves, Q heatmaps and the MDP graph.

The RMSE curves are the figure "Critic calibration in the toy MDP" of the paper; the heatmaps its toy example box
(the Q-mismatch panel).

matplotlib with the Agg backend only; every function reads the JSON-able numbers of
:mod:`sb3_cfp.toy.experiment` and writes one PNG.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LinearSegmentedColormap  # noqa: E402
from matplotlib.patches import FancyArrowPatch  # noqa: E402
from scipy.stats import t as student_t  # noqa: E402

from sb3_cfp.common.figures import save_figure  # noqa: E402
from sb3_cfp.toy.mdp import BAD_TERMINAL, CANVAS_SIDE, GOOD_TERMINAL, ToyMDP  # noqa: E402

#: Light gray (similar) to dark blue (different), as the paper's difference maps.
DIFF_CMAP = LinearSegmentedColormap.from_list("gray_to_blue", ["#e9e9e9", "#9ecae1", "#2171b5", "#08306b"])

ARM_COLORS = {"o2o": "#d95f02", "cfp": "#1b9e77"}


def mean_and_ci95(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over seeds and the half-width of its 95% Student-t confidence interval.

    :param curves: (n_seeds, n_steps)
    :return: (mean, half-width), each (n_steps,); the half-width is 0 for a single seed
    """
    n = curves.shape[0]
    mean = curves.mean(axis=0)
    if n < 2:
        return mean, np.zeros_like(mean)
    return mean, float(student_t.ppf(0.975, n - 1)) * curves.std(axis=0, ddof=1) / math.sqrt(n)


def plot_rmse_curves(steps: list[int], rmse: dict[str, np.ndarray], path: Path, title: str = "") -> None:
    """RMSE to Q^{pi_hat_on} during online fine-tuning, mean over seeds with a 95% CI band (the figure "Critic
    calibration in the toy MDP").

    :param steps: recorded update counts
    :param rmse: ``{"o2o": (n_seeds, n_steps), "cfp": (n_seeds, n_steps)}``
    :param path: output PNG
    :param title: figure title
    """
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for name, label in (("o2o", "O2O (critic from $\\phi_{off}$)"), ("cfp", "CFP (critic from $\\phi_{init}$)")):
        curves = np.asarray(rmse[name])
        mean, half = mean_and_ci95(curves)
        ax.plot(steps, mean, color=ARM_COLORS[name], label=f"{label}, n={curves.shape[0]}")
        ax.fill_between(steps, mean - half, mean + half, color=ARM_COLORS[name], alpha=0.25, linewidth=0)
    ax.set_xlabel("online TD updates")
    ax.set_ylabel("RMSE to $Q^{\\hat\\pi_{on}}$ over valid edges")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title or "Toy MDP: critic error during online fine-tuning (mean, 95% CI)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path)
    plt.close(fig)


def _heatmap(
    ax: plt.Axes, matrix: np.ndarray, title: str, cmap: str | LinearSegmentedColormap, vmin: float, vmax: float
) -> matplotlib.image.AxesImage:
    """Draw one masked (S, S) matrix; NaN cells (no edge) are left white."""
    image = ax.imshow(np.ma.masked_invalid(matrix), cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest")
    n = matrix.shape[0]
    ax.set_xticks(range(n))
    ax.set_yticks(range(n))
    ax.tick_params(labelsize=6)
    ax.set_xlabel("destination $s'$")
    ax.set_ylabel("state $s$")
    ax.set_title(title)
    return image


def plot_q_heatmaps(
    q_off: np.ndarray, q_on: np.ndarray, q_o2o: np.ndarray, q_cfp: np.ndarray, path: Path, seed: int = 0
) -> None:
    """The Q maps of the toy example box (its Q-mismatch panel): targets and critics (left), absolute differences
    (right).

    :param q_off: (S, S) offline target Q^{pi_hat_off}
    :param q_on: (S, S) online target Q^{pi_hat_on}
    :param q_o2o: (S, S) final O2O critic
    :param q_cfp: (S, S) final CFP critic
    :param path: output PNG
    :param seed: the seed shown (for the title)
    """
    values = [q_off, q_on, q_o2o, q_cfp]
    vmin = float(np.nanmin([np.nanmin(v) for v in values]))
    vmax = float(np.nanmax([np.nanmax(v) for v in values]))
    diffs = {
        "|O2O - $Q^{\\hat\\pi_{off}}$|": np.abs(q_o2o - q_off),
        "|O2O - $Q^{\\hat\\pi_{on}}$|": np.abs(q_o2o - q_on),
        "|CFP - $Q^{\\hat\\pi_{off}}$|": np.abs(q_cfp - q_off),
        "|CFP - $Q^{\\hat\\pi_{on}}$|": np.abs(q_cfp - q_on),
    }
    dmax = float(np.nanmax([np.nanmax(d) for d in diffs.values()]))
    fig, axes = plt.subplots(2, 4, figsize=(17.0, 8.0), layout="constrained")
    left = [
        ("offline target $Q^{\\hat\\pi_{off}}$", q_off),
        ("online target $Q^{\\hat\\pi_{on}}$", q_on),
        ("O2O critic (after online)", q_o2o),
        ("CFP critic (after online)", q_cfp),
    ]
    q_image = None
    for ax, (title, q) in zip(axes[:, :2].ravel(), left):
        q_image = _heatmap(ax, q, title, "RdYlGn", vmin, vmax)
    d_image = None
    for ax, (title, d) in zip(axes[:, 2:].ravel(), diffs.items()):
        d_image = _heatmap(ax, d, title, DIFF_CMAP, 0.0, dmax)
    fig.colorbar(q_image, ax=axes[:, :2].ravel().tolist(), shrink=0.8, label="Q")
    fig.colorbar(d_image, ax=axes[:, 2:].ravel().tolist(), shrink=0.8, label="absolute difference")
    fig.suptitle(f"Toy MDP Q(s, s') on the valid edges (seed {seed}); white: no edge")
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path)
    plt.close(fig)


def _canvas_xy(state: int) -> tuple[float, float]:
    """Plot position of a state on the 4x4 canvas (row 0 at the top)."""
    return float(state % CANVAS_SIDE), float(CANVAS_SIDE - 1 - state // CANVAS_SIDE)


def plot_mdp_graph(mdp: ToyMDP, path: Path) -> None:
    """The directed graph of the table "Possible transitions of the sixteen-state directed MDP" on the canvas, with
    hazards, terminals and edge costs.

    :param mdp: the MDP
    :param path: output PNG
    """
    costs = dict(mdp.edge_costs)
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    for s, s_next in mdp.edges:
        s, s_next = int(s), int(s_next)
        start, end = _canvas_xy(s), _canvas_xy(s_next)
        cost = costs.get((s, s_next), 0.0)
        # Edges longer than one canvas step bend more, so that they clear the nodes they would cross.
        rad = 0.18 if math.dist(start, end) < 1.5 else 0.32
        color = "#2b8cbe" if cost < 0 else "#e34a33" if cost > 0 else "#888888"
        arrow = FancyArrowPatch(
            start,
            end,
            connectionstyle=f"arc3,rad={rad}",
            arrowstyle="-|>",
            mutation_scale=11,
            color=color,
            linewidth=1.6 if cost else 0.9,
            shrinkA=15,
            shrinkB=15,
            zorder=1,
        )
        ax.add_patch(arrow)
        if cost:
            # The middle of the quadratic Bezier drawn by arc3 (control point: chord middle + rad * normal).
            dx, dy = end[0] - start[0], end[1] - start[1]
            control = ((start[0] + end[0]) / 2 + rad * dy, (start[1] + end[1]) / 2 - rad * dx)
            u = 0.5
            lx, ly = ((1 - u) ** 2 * start[i] + 2 * (1 - u) * u * control[i] + u**2 * end[i] for i in (0, 1))
            label_box = {"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.8}
            ax.text(lx, ly, f"{cost:+.2f}", fontsize=10, color=color, ha="center", va="center", bbox=label_box)
    terminal_rewards = dict(mdp.terminal_rewards)
    for s in range(mdp.n_states):
        x, y = _canvas_xy(s)
        if s == BAD_TERMINAL:
            face, label = "#de2d26", f"{s}\n{terminal_rewards[s]:+g}"
        elif s == GOOD_TERMINAL:
            face, label = "#31a354", f"{s}\n{terminal_rewards[s]:+g}"
        elif s in mdp.hazards:
            face, label = "#fdae6b", f"{s}\nH"
        else:
            face, label = "#f0f0f0", str(s)
        ax.scatter([x], [y], s=1400, c=face, edgecolors="black", zorder=2)
        ax.text(x, y, label, ha="center", va="center", fontsize=10, zorder=3)
    ax.set_xlim(-0.6, CANVAS_SIDE - 0.4)
    ax.set_ylim(-0.6, CANVAS_SIDE - 0.4)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(
        f"Toy MDP: {len(mdp.edges)} directed edges, $\\gamma$ = {mdp.gamma}; base reward {mdp.base_reward}, "
        f"hazard (H) {mdp.hazard_penalty}\nedge costs c(s, s') added to the reward: blue < 0, red > 0",
        fontsize=10,
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, bbox_inches="tight")
    plt.close(fig)
