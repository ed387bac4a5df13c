"""Figures of a study: measures by cell (the paper's Figures 3–5), logbooks and trajectories."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .trajectories import plot_trials  # noqa: E402

DPI = 100


def _range_label(distance: tuple[float, float]) -> str:
    return f"{distance[0]:g}–{distance[1]:g}"


def measure_by_cell(runs: Sequence[dict[str, Any]], key: str, ylabel: str, title: str, path: Path,
                    scale: float = 1.0) -> Path:
    """Mean (± standard error over runs) of ``key`` against w, one line per distance range.

    The noise levels are spaced evenly (they are categories of the design, 0 and 0.2 included).
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    levels = sorted({r["noise"] for r in runs})
    position = {w: i for i, w in enumerate(levels)}
    for distance in sorted({tuple(r["distance"]) for r in runs}):
        means, errors, xs = [], [], []
        for w in levels:
            values = [r[key] * scale for r in runs
                      if r["noise"] == w and tuple(r["distance"]) == distance and r.get(key) is not None
                      and np.isfinite(r[key])]
            if values:
                xs.append(position[w])
                means.append(float(np.mean(values)))
                errors.append(float(np.std(values, ddof=1) / np.sqrt(len(values))) if len(values) > 1 else 0.0)
        if xs:
            ax.errorbar(xs, means, yerr=errors, marker="o", capsize=3, label=f"distance {_range_label(distance)}")
    ax.set_xlabel("sensor noise w")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.set_xticks(range(len(levels)), [f"{w:g}" for w in levels])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def logbooks(curves: dict[int, list[list[float]]], cells: Sequence[Any], noise_levels: Sequence[float],
             ranges: Sequence[tuple[float, float]], path: Path) -> Path:
    """Best training fitness so far over generations, every run, one panel per cell."""
    rows, cols = len(ranges), len(noise_levels)
    fig, axes = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.0 * rows + 0.6), squeeze=False,
                             sharex=True)
    for cell in cells:
        r, c = divmod(cell.index, cols)
        ax = axes[r][c]
        for curve in curves.get(cell.index, []):
            ax.plot(range(len(curve)), curve, lw=0.8, alpha=0.8)
        ax.set_title(cell.condition.label(), fontsize=8)
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        low, high = ax.get_ylim()
        if high - low < 10:  # a flat run (doing nothing) should look flat, not like noise
            middle = (low + high) / 2
            ax.set_ylim(middle - 5, middle + 5)
        ax.tick_params(labelsize=6)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("generation", fontsize=7)
    for row in axes:
        row[0].set_ylabel("best fitness", fontsize=7)
    fig.suptitle("Training fitness of the best program so far, every run", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def trajectories(traces, title: str, path: Path, params) -> Path:
    plot_trials(traces, str(path), title=title, params=params, max_trials=3)
    return path


def yardsticks(rows: Sequence[tuple[str, Any, float | None]], path: Path, judged: Sequence[Any] | None = None) -> Path:
    """Per cell, on the cell's test pairs: doing nothing, best baseline, evolved, Bayes policy and
    clairvoyant bound; and, where the cells were judged (``judged``: studies.margin.JudgedValues or
    None per row), beside it the same programs on the judging pairs, each ± one standard error, with
    the median run. On 30 test pairs a program's mean is uncertain by tens of points in the noisy
    cells, so the judged panel is the one to read a shortfall from."""
    panels = 2 if judged is not None and any(j is not None for j in judged) else 1
    fig, axes = plt.subplots(1, panels, figsize=(7.5 if panels == 1 else 12.5, 0.45 * len(rows) + 1.5),
                             sharey=True, squeeze=False)
    ax = axes[0][0]
    marks = [("nothing", "x", "0.5"), ("best baseline", "s", "tab:blue"), ("evolved", "o", "tab:red"),
             ("Bayes policy", "D", "tab:green"), ("clairvoyant bound", "|", "black")]
    for y_pos, (_, y, evolved) in enumerate(rows):
        values = [y.nothing, y.best_baseline.test_fitness, evolved, y.bayes, y.clairvoyant]
        ax.plot([min(v for v in values if v is not None), max(v for v in values if v is not None)],
                [y_pos, y_pos], color="0.85", lw=1, zorder=1)
        for (name, marker, colour), value in zip(marks, values, strict=True):
            if value is not None:
                ax.scatter([value], [y_pos], marker=marker, color=colour, s=40, zorder=3,
                           label=name if y_pos == 0 else None)
    ax.set_yticks(range(len(rows)), [r[0] for r in rows], fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("fitness on the cell's test pairs")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3, frameon=False)
    if panels == 2:
        right = axes[0][1]
        judged_marks = [("nothing", "x", "0.5"), ("best baseline", "s", "tab:blue"),
                        ("picked run", "o", "tab:red"), ("median run", "v", "tab:orange")]
        labelled = set()
        for y_pos, values in enumerate(judged):
            if values is None:
                continue
            picked = values.runs[values.picked]
            points = [values.nothing, values.baseline, picked, (values.median_run, None)]
            means = [m for m, _ in points]
            right.plot([min(means), max(means)], [y_pos, y_pos], color="0.85", lw=1, zorder=1)
            for (name, marker, colour), (mean, error) in zip(judged_marks, points, strict=True):
                right.errorbar([mean], [y_pos], xerr=None if error is None else [[error], [error]], fmt=marker,
                               color=colour, ms=6, capsize=3, zorder=3,
                               label=None if name in labelled else name)
                labelled.add(name)
        right.set_xlabel("judged: fitness on 5000 fresh pairs, ± 1 s.e.")
        right.grid(axis="x", alpha=0.3)
        right.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=4, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path
