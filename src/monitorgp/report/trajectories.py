"""Trajectory figures: the world, the robot's path and each monitoring point with its reading."""

from __future__ import annotations

import math
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")  # files only: never needs a screen
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from ..sim import DEFAULT_PARAMS, SimParams, TrialTrace  # noqa: E402


def _frame(trial: TrialTrace):
    """Rotation that puts the goal's face normal along +x (start to the right of the goal)."""
    nx = trial.start[0] - trial.goal[0]
    ny = trial.start[1] - trial.goal[1]
    norm = math.hypot(nx, ny) or 1.0
    nx, ny = nx / norm, ny / norm
    return lambda x, y: (x * nx + y * ny, -x * ny + y * nx)


def draw_trial(ax, trial: TrialTrace, params: SimParams = DEFAULT_PARAMS) -> None:
    """Draw one traced trial on ``ax``: obstacle, goal, start, path, monitoring points.

    Every trial is drawn in the same frame, rotated so that the robot starts to the right of
    the goal (the square obstacle is symmetric, so nothing else changes).
    """
    rotate = _frame(trial)
    half = params.obstacle_size / 2.0
    ax.add_patch(Rectangle((-half, -half), 2 * half, 2 * half, color="0.55", zorder=1))
    path = [rotate(*trial.start)] + [rotate(e["x"], e["y"]) for e in trial.events if e["op"] == "MOVE"]
    xs = [p[0] for p in path]
    ys = [p[1] for p in path]
    ax.plot(xs, ys, "-", color="tab:blue", lw=1.2, zorder=2, label="path")
    ax.plot(xs[0], ys[0], "o", color="tab:green", ms=6, zorder=3, label="start")
    ax.plot(*rotate(*trial.goal), "*", color="tab:red", ms=11, zorder=4, label="goal")
    ax.plot(xs[-1], ys[-1], "s", color="tab:blue", ms=5, zorder=3, label="end")
    points = [(rotate(p["x"], p["y"]), p["value"]) for p in trial.monitoring_points]
    if points:
        ax.plot([q[0] for q, _ in points], [q[1] for q, _ in points], "D", color="tab:orange",
                ms=5, zorder=5, label="reading")
        for i, (q, value) in enumerate(points):
            # Alternate label sides so readings taken close together stay legible.
            ax.annotate(f"{value:.2f}", q, textcoords="offset points",
                        xytext=(0, 6 if i % 2 == 0 else -12), ha="center", fontsize=7,
                        color="tab:orange")
    ax.set_xlim(min(min(xs), -half) - 0.4, max(max(xs), half) + 0.4)
    ax.set_ylim(min(min(ys), -1.2) - 0.2, max(max(ys), 1.2) + 0.2)
    ax.set_aspect("equal", adjustable="box")
    m = trial.measures
    ax.set_title(
        f"trial {trial.trial}: start {trial.start_distance:.2f} from the goal, ends "
        f"{m['final_distance']:.2f} away; {m['readings']} readings, {m['hits']} hits, "
        f"fitness {m['fitness']:.0f}",
        fontsize=8,
    )
    ax.tick_params(labelsize=7)


def plot_trials(
    trials: Sequence[TrialTrace],
    path: str,
    title: str = "",
    params: SimParams = DEFAULT_PARAMS,
    max_trials: int = 9,
) -> int:
    """Write a PNG with one panel per trial (at most ``max_trials``); returns panels drawn."""
    shown = list(trials)[:max_trials]
    rows = len(shown)
    height = 1.5 * rows + 1.0
    fig, axes = plt.subplots(rows, 1, figsize=(10, height), squeeze=False)
    for ax, trial in zip(axes.flat, shown, strict=False):
        draw_trial(ax, trial, params)
    # One distance scale for every panel, so paths of different lengths compare at a glance.
    left = min(ax.get_xlim()[0] for ax in axes.flat)
    right = max(ax.get_xlim()[1] for ax in axes.flat)
    for ax in axes.flat:
        ax.set_xlim(left, right)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    if title:
        fig.suptitle(title, fontsize=10, y=1 - 0.1 / height, va="top")
    # Fixed margins in inches (the title above, the legend below, each panel's title and tick
    # labels between panels): tight_layout measured every text and took half a report's figure time.
    gap, top, bottom = 0.5, 0.7, 0.45
    panel = (height - top - bottom - gap * (rows - 1)) / rows
    fig.subplots_adjust(left=0.05, right=0.99, top=1 - top / height, bottom=bottom / height, hspace=gap / panel)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return len(shown)
