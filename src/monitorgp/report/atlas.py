"""The strategy atlas drawn: its maps and transfer matrix as figures (PNG), its tables (CSV), its
reading as Markdown, and its section of the study report's page.

What they show is read from the store by :mod:`monitorgp.studies.atlas`: the optimum's family, its
lead and the Bayes policy's value at every grid point; the evolved winners' class on the subgrid;
each cell's winner scored on every other cell.
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..studies import AtlasReading, Transfer, paper, summary_lines
from ..yardsticks import FAMILIES as BASELINE_FAMILIES

# ----------------------------------------------------------------------------- figures

def _family_colours() -> dict[str, Any]:
    import matplotlib.pyplot as plt

    palette = plt.get_cmap("tab10").colors
    return {family: palette[i % len(palette)] for i, family in enumerate(BASELINE_FAMILIES)}


CLASS_COLOURS = {paper.PROPORTIONAL: "#4c72b0", paper.CHECK: "#dd8452", paper.NO_MONITORING: "#8c8c8c",
                 paper.PERIODIC: "#55a868", None: "#ffffff"}


@dataclass(frozen=True)
class NoiseAxis:
    """Noise levels as evenly spaced columns (the grid is finer at low w, where strategies change),
    so every map of an atlas has the same x axis; a level off the grid sits between its neighbours."""

    levels: tuple[float, ...]

    def x(self, w: float) -> float:
        return float(np.interp(w, sorted(self.levels), np.arange(len(self.levels))))

    def span(self, w: float) -> tuple[float, float]:
        return self.x(w) - 0.5, self.x(w) + 0.5

    def draw(self, ax) -> None:
        levels = sorted(self.levels)
        ax.set_xlim(-0.5, len(levels) - 0.5)
        ax.set_xticks(range(len(levels)), [f"{w:g}" for w in levels], fontsize=7)


def _mark_paper_cells(ax, axis: NoiseAxis, with_text: bool) -> None:
    """The paper's cells: a bar over each distance range at its noise level, and its Table 1 entry
    beside it (left of the lowest noise level and right of the others, staggered so none overlap)."""
    levels = sorted({w for w, _ in paper.TABLE_1})
    for (w, (lo, hi)), entry in paper.TABLE_1.items():
        x = axis.x(w)
        ax.plot([x, x], [lo, hi], color="black", lw=1.0)
        ax.plot([x], [(lo + hi) / 2], "o", ms=3, mfc="white", mec="black")
        if with_text:
            rank = levels.index(w)
            left = rank == 0 or rank == len(levels) - 1
            ax.annotate(entry.split(",")[0], (x, (lo + hi) / 2), xytext=(-3 if left else 3, (rank % 2) * 7 - 3.5),
                        textcoords="offset points", fontsize=5.5, va="center", ha="right" if left else "left",
                        bbox={"boxstyle": "round,pad=0.1", "fc": "white", "alpha": 0.75, "lw": 0})


def _cells(ax, rectangles: list[tuple[float, float, float, float, Any]]) -> None:
    from matplotlib.patches import Rectangle

    for left, right, low, high, colour in rectangles:
        ax.add_patch(Rectangle((left, low), right - left, high - low, facecolor=colour, edgecolor="white", lw=0.3))


def phase_figure(reading: AtlasReading, path: Path) -> Path:
    """Rows: the optimum's family, its lead over the runner-up, the Bayes policy's value;
    one column per monitoring cost; the paper's 15 cells marked with their Table 1 entries."""
    import matplotlib.pyplot as plt
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.patches import Patch

    colours = _family_colours()
    design = reading.design
    costs, noise, ranges = list(design.monitor_costs), list(design.noise_levels), list(design.distance_ranges)
    axis = NoiseAxis(tuple(noise))
    leads = [p.lead for p in reading.phase] or [0.0]
    values = [p.bayes for p in reading.phase] or [0.0]
    lead_scale = ScalarMappable(Normalize(0.0, max(1.0, max(leads))), "viridis")
    bayes_scale = ScalarMappable(Normalize(min(values), max(values) + 1e-9), "magma")
    fig, axes = plt.subplots(3, len(costs), figsize=(4.3 * len(costs), 11), squeeze=False, sharex=True, sharey=True,
                             layout="constrained")
    shown = set()
    for column, cost in enumerate(costs):
        family_cells, lead_cells, bayes_cells = [], [], []
        for point in (p for p in reading.phase if p.cost == cost):
            box = (*axis.span(point.noise), point.distance[0], point.distance[1])
            family_cells.append((*box, colours[point.family]))
            lead_cells.append((*box, lead_scale.to_rgba(point.lead)))
            bayes_cells.append((*box, bayes_scale.to_rgba(point.bayes)))
            shown.add(point.family)
        for row, cells, title in ((0, family_cells, "best tuned family"), (1, lead_cells, "its lead over the runner-up"),
                                  (2, bayes_cells, "Bayes policy's fitness")):
            ax = axes[row][column]
            _cells(ax, cells)
            _mark_paper_cells(ax, axis, with_text=row == 0)
            ax.set_title(f"{title}, monitoring cost {cost:g}", fontsize=9)
            axis.draw(ax)
            ax.set_ylim(min(lo for lo, _ in ranges), max(hi for _, hi in ranges))
        axes[2][column].set_xlabel("noise w")
    for row in axes:
        row[0].set_ylabel("start distance")
    fig.colorbar(lead_scale, ax=list(axes[1]), shrink=0.8, label="lead (training fitness)")
    fig.colorbar(bayes_scale, ax=list(axes[2]), shrink=0.8, label="fitness")
    handles = [Patch(color=colours[f], label=f) for f in BASELINE_FAMILIES if f in shown]
    fig.legend(handles=handles, loc="outside upper center", ncol=min(6, max(1, len(handles))), fontsize=8, frameon=False)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def evolution_figure(reading: AtlasReading, path: Path) -> Path:
    """The evolved winners' class on the subgrid, on the phase map's axes, with the share of the
    margin the best run reached; a cross where evolution missed the optimum's class or 95%."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    design = reading.design
    evolution = design.evolution()
    noise, ranges = list(evolution.noise_levels), list(evolution.distance_ranges)
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.8), sharey=True, layout="constrained")
    by_key = {(p.noise, p.distance): p for p in reading.evolved}
    optimum = {(p.noise, p.distance): p for p in reading.phase if p.cost == design.sim.monitor_cost}
    axis = NoiseAxis(design.noise_levels)  # the phase maps' axis, so the two can be laid side by side
    for ax, title in zip(axes, ("optimum (best tuned family's class)", "evolved winner's class, best-run share"),
                         strict=True):
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("noise w")
        axis.draw(ax)
        ax.set_ylim(min(lo for lo, _ in design.distance_ranges), max(hi for _, hi in design.distance_ranges))
    for w in noise:
        for d in ranges:
            left, right = axis.span(w)
            opt = optimum.get((w, d))
            if opt is not None:
                _cells(axes[0], [(left, right, d[0], d[1], CLASS_COLOURS[paper.baseline_class(opt.family)])])
                axes[0].text((left + right) / 2, sum(d) / 2, opt.family, ha="center", va="center", fontsize=6)
            point = by_key.get((w, d))
            if point is None:
                continue
            _cells(axes[1], [(left, right, d[0], d[1], CLASS_COLOURS[point.evolved_class])])
            mark = "" if point.found else " ✗"
            axes[1].text((left + right) / 2, sum(d) / 2, f"{point.best_share:.2f}{mark}", ha="center", va="center",
                         fontsize=7)
    for ax in axes:
        _mark_paper_cells(ax, axis, with_text=False)
    axes[0].set_ylabel("start distance")
    handles = [Patch(color=CLASS_COLOURS[k], label=k) for k in (paper.PROPORTIONAL, paper.CHECK, paper.NO_MONITORING,
                                                               paper.PERIODIC)]
    fig.legend(handles=handles, loc="outside upper center", ncol=4, fontsize=8, frameon=False)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def transfer_figure(transfer: Transfer, path: Path) -> Path:
    import matplotlib.pyplot as plt

    n = len(transfer.cells)
    fig, axes = plt.subplots(1, 2, figsize=(13, 6.6), sharey=True, layout="constrained")
    for ax, matrix, title in ((axes[0], transfer.evolved, "evolved winner of the row's cell"),
                              (axes[1], transfer.tuned, "best tuned program of the row's cell")):
        image = ax.imshow(np.clip(matrix, -1, 1.5), cmap="RdYlGn", vmin=-1, vmax=1.5)
        ax.set_title(f"{title}: share of the column's margin", fontsize=9)
        ax.set_xticks(range(n), transfer.cells, rotation=90, fontsize=6)
        ax.set_yticks(range(n), transfer.cells, fontsize=6)
        for i in range(n):
            for j in range(n):
                ax.text(j, i, f"{matrix[i, j]:.1f}", ha="center", va="center", fontsize=4.5)
    fig.colorbar(image, ax=list(axes), shrink=0.7, label="share of margin (clipped to −1…1.5)")
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def write_atlas_figures(reading: AtlasReading, out: Path) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    made = {}
    if reading.phase:
        made["atlas_phase"] = phase_figure(reading, out / "atlas_phase.png")
    if reading.evolved:
        made["atlas_evolution"] = evolution_figure(reading, out / "atlas_evolution.png")
    if reading.transfer is not None:
        made["atlas_transfer"] = transfer_figure(reading.transfer, out / "atlas_transfer.png")
    return made


# ----------------------------------------------------------------------------- the study report's section

def atlas_html(reading: AtlasReading, made: dict[str, Path], image) -> str:
    """The atlas section of the study report; ``image(path, alt)`` embeds a figure."""
    esc = html.escape
    parts = ["<h2>Strategy atlas</h2>", "<ul>"]
    parts += [f"<li>{esc(line)}</li>" for line in summary_lines(reading)]
    parts.append("</ul>")
    for key, alt in (("atlas_phase", "Atlas: the best tuned family, its lead and the Bayes policy's value"),
                     ("atlas_evolution", "Atlas: where evolution finds the optimum"),
                     ("atlas_transfer", "Atlas: each cell's winner on every other cell")):
        if key in made:
            parts.append(image(made[key], alt))
    return "".join(parts)


# ----------------------------------------------------------------------------- files

def write_atlas(reading: AtlasReading, out: Path) -> dict[str, Path]:
    """The atlas's tables (CSV), figures (PNG) and reading (Markdown) in ``out``."""
    import pandas as pd

    out.mkdir(parents=True, exist_ok=True)
    made = write_atlas_figures(reading, out)
    pd.DataFrame(reading.phase_rows()).to_csv(out / "atlas_phase.csv", index=False)
    made["phase_table"] = out / "atlas_phase.csv"
    if reading.evolved:
        pd.DataFrame([p.row() for p in reading.evolved]).to_csv(out / "atlas_evolution.csv", index=False)
        made["evolution_table"] = out / "atlas_evolution.csv"
    if reading.transfer is not None:
        t = reading.transfer
        rows = [{"program": kind, "family": family, "from": t.cells[i], **{t.cells[j]: round(float(m[i, j]), 3)
                                                                           for j in range(len(t.cells))}}
                for kind, m, families in (("evolved", t.evolved, [""] * len(t.cells)),
                                          ("tuned", t.tuned, t.tuned_families))
                for i, family in enumerate(families)]
        pd.DataFrame(rows).to_csv(out / "atlas_transfer.csv", index=False)
        made["transfer_table"] = out / "atlas_transfer.csv"
    lines = [f"# Strategy atlas `{reading.design.name}`", ""]
    lines += [f"- {line}" for line in summary_lines(reading)]
    lines += [""] + [f"![{key}]({path.name})" for key, path in made.items() if path.suffix == ".png"]
    (out / "atlas.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    made["markdown"] = out / "atlas.md"
    return made
