"""The study report: one self-contained HTML page, its figures as PNG, and a Markdown summary.

Every piece of text shown in the page goes through ``html.escape``; images are embedded as data
URIs so the page can be opened, mailed or archived alone.
"""

from __future__ import annotations

import base64
import html
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..experiment import Experiment, Store, StoreError
from ..language import parse_program
from ..reading import FAMILIES as STRATEGY_FAMILIES
from ..reading import StrategyReading, read_strategy
from ..sim import trace
from ..studies import (
    JUDGING_PAIRS,
    CellSummary,
    cell_margins,
    paper,
    read_atlas,
    share_of_margin,
    stored_design,
    summarize,
    summary_lines,
)
from . import figures
from .atlas import atlas_html, write_atlas_figures
from .stats import Anova, Hypothesis, hypotheses, two_way_anova


@dataclass
class StudyAnalysis:
    experiment: Experiment
    cells: list[CellSummary]
    strategies: dict[int, StrategyReading]  # cell index → reading of the cell's best program
    runs: list[dict[str, Any]]  # every finished run: its condition, fitness, strategy, measures
    curves: dict[int, list[list[float]]]  # cell index → best-so-far curve of each run
    anova: Anova | None
    anova_note: str
    hypotheses: list[Hypothesis]
    traces: dict[int, list] = field(default_factory=dict)  # cell index → traces of its best on 3 pairs
    yardsticks: dict[int, Any] = field(default_factory=dict)  # cell index → CellYardsticks (if computed)
    atlas: Any = None  # the store's strategy atlas (studies.AtlasReading), if it holds one
    share_errors: dict[int, float | None] = field(default_factory=dict)  # cell → s.e. of the best run's share
    # cell → (best run's, median run's) share of the margin judged on the judging pairs (studies.margin)
    judged: dict[int, tuple[float, float]] = field(default_factory=dict)
    # cell → the judged fitness of doing nothing, the best baseline and each run, with errors
    judged_values: dict[int, Any] = field(default_factory=dict)

    @property
    def missing(self) -> list[CellSummary]:
        return [c for c in self.cells if c.finished == 0]

    @property
    def incomplete(self) -> list[CellSummary]:
        return [c for c in self.cells if 0 < c.finished < c.runs]


def analyse_study(store: Store, experiment_id: int, experiment: Experiment) -> StudyAnalysis:
    """Read, classify and test everything the report shows. Raises StoreError if nothing is done."""
    cells = summarize(store, experiment_id, experiment)
    finished = sum(c.finished for c in cells)
    if finished == 0:
        total = sum(c.runs for c in cells)
        raise StoreError(f"{store.path}: experiment {experiment.name!r} has no finished run yet (0 of {total}); "
                         f"run `monitorgp experiment` first")
    by_index = {cell.index: cell for cell in experiment.cells()}
    test_trials = {
        c.index: by_index[c.index].condition.test_trials(experiment.test_seed(by_index[c.index]),
                                                         experiment.ga.test_pairs, experiment.sim)
        for c in cells if c.finished
    }
    runs: list[dict[str, Any]] = []
    curves: dict[int, list[list[float]]] = {}
    strategies: dict[int, StrategyReading] = {}
    traces: dict[int, list] = {}
    best_ids = {c.best_run_id: c.index for c in cells if c.best_run_id is not None}
    for cell_index, _replicate, record in store.experiment_runs(experiment_id):
        if not record.finished:
            continue
        genome = parse_program(record.best_program, source=f"run {record.id}")
        trials = test_trials[cell_index]
        traced = trace(genome, trials, experiment.sim)
        reading = read_strategy(genome, trials, experiment.sim, traced)
        if record.id in best_ids:
            strategies[cell_index] = reading
            traces[cell_index] = traced[:3]
        condition = by_index[cell_index].condition
        runs.append({
            "run_id": record.id, "cell": cell_index, "noise": condition.noise, "distance": condition.distance,
            "train_fitness": record.best_fitness, "test_fitness": record.test_fitness,
            "families": reading.families, "strategy": reading.text,
            "monitor_cost": reading.measures["monitor_cost"], "pr_share": reading.measures["pr_share"],
            "pr_constant": reading.measures["pr_constant"], "readings": reading.measures["readings"],
        })
        curves.setdefault(cell_index, []).append([row.best_so_far for row in store.logbook(record.id)])
    frame = pd.DataFrame({"fitness": [r["test_fitness"] for r in runs],
                          "noise": [r["noise"] for r in runs],
                          "distance": [sum(r["distance"]) / 2 for r in runs]})
    try:
        anova, note = two_way_anova(frame), ""
    except ValueError as exc:
        anova, note = None, str(exc)
    from ..yardsticks import CellYardsticks

    yardsticks = {cell: CellYardsticks.from_dict(data) for cell, data in store.yardsticks(experiment_id).items()}
    share_errors, judged, judged_values = {}, {}, {}
    for margin in cell_margins(store, experiment_id, experiment):
        index = next(c.index for c in cells if c.condition == margin.condition)
        share_errors[index] = margin.best_share_se
        judged[index] = (margin.judged_best_share, margin.judged_median_share)
        if margin.judged_values is not None:
            judged_values[index] = margin.judged_values
    design = stored_design(store)
    atlas = read_atlas(store, design) if design is not None else None
    return StudyAnalysis(experiment, cells, strategies, runs, curves, anova, note, hypotheses(runs), traces, yardsticks,
                         atlas, share_errors, judged, judged_values)


# ----------------------------------------------------------------------------- output


def _num(value: float | None, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:.{digits}f}"


def _p(value: float | None) -> str:
    if value is None:
        return "–"
    return "< .0001" if value < 1e-4 else f"{value:.4f}"


def write_figures(study: StudyAnalysis, out: Path) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    e = study.experiment
    made = {
        "monitor_cost": figures.measure_by_cell(study.runs, "monitor_cost", "monitoring cost per trial",
                                                "Monitoring cost by cell (mean ± s.e. over runs)", out / "monitoring_cost.png"),
        "pr_share": figures.measure_by_cell(study.runs, "pr_share", "% of distance under PR",
                                            "Distance travelled under proportional reduction", out / "pr_share.png", 100.0),
        "fitness": figures.measure_by_cell(study.runs, "test_fitness", "test fitness",
                                           "Cell means of test fitness (interaction plot)", out / "fitness_interaction.png"),
        "logbooks": figures.logbooks(study.curves, e.cells(), e.noise_levels, e.distance_ranges, out / "logbooks.png"),
    }
    if study.yardsticks:
        made["yardsticks"] = figures.yardsticks(
            [(c.condition.label(), study.yardsticks[c.index], c.test_fitness) for c in study.cells
             if c.index in study.yardsticks], out / "yardsticks.png",
            judged=[study.judged_values.get(c.index) for c in study.cells if c.index in study.yardsticks])
    for cell in study.cells:
        if cell.index in study.traces:
            made[f"trajectories_{cell.index}"] = figures.trajectories(
                study.traces[cell.index], f"best program of {cell.condition.label()} on 3 test pairs",
                out / f"trajectories_cell{cell.index:02d}.png", e.sim)
    if study.atlas is not None:
        made.update(write_atlas_figures(study.atlas, out))
    return made


def cell_agreement(study: StudyAnalysis, cell) -> bool | None:
    """Whether the cell's best program agrees with Table 1 by the one rule of :mod:`.paper`
    (None: no finished run yet, or not a cell of the paper)."""
    reading = study.strategies.get(cell.index)
    if reading is None:
        return None
    return paper.agrees(paper.reader_class(reading.families), cell.condition.noise, cell.condition.distance)


def agreement_text(study: StudyAnalysis) -> str:
    verdicts = [cell_agreement(study, c) for c in study.cells]
    judged = [v for v in verdicts if v is not None]
    if not judged:
        return "No cell of the paper's Table 1 has a finished run yet."
    return (f"{sum(judged)} of {len(judged)} cells agree with Table 1 in strategy class (✓): proportional "
            "(PR, DPR, PR², with a blind or sideways start), check, no monitoring or periodic; the marks "
            "'monitors once' and 'passes beside' are not part of the rule (monitorgp.studies.paper).")


def _table1(study: StudyAnalysis) -> tuple[list[str], list[list[tuple[str, str]]]]:
    """Header and rows of the strategy table: (ours, paper's) per cell; ours marked ✓ / ✗ by the agreement rule."""
    e = study.experiment
    header = ["distance"] + [f"w = {w:g}" for w in e.noise_levels]
    rows = []
    per_row = len(e.noise_levels)
    for r, distance in enumerate(e.distance_ranges):
        row = [(f"{distance[0]:g}–{distance[1]:g}", "")]
        for cell in study.cells[r * per_row:(r + 1) * per_row]:
            reading = study.strategies.get(cell.index)
            ours = "not run yet" if reading is None else reading.text
            agrees = cell_agreement(study, cell)
            if agrees is not None:
                ours = ("✓ " if agrees else "✗ ") + ours
            if reading is not None and cell.finished < cell.runs:
                ours += f" ({cell.finished}/{cell.runs} runs)"
            row.append((ours, paper.TABLE_1.get((cell.condition.noise, cell.condition.distance), "")))
        rows.append(row)
    return header, rows


def _status_text(study: StudyAnalysis) -> str:
    done = sum(c.finished for c in study.cells)
    total = sum(c.runs for c in study.cells)
    text = f"{done} of {total} runs finished."
    if study.missing:
        text += " Cells with no finished run (shown as missing): " + ", ".join(c.condition.label() for c in study.missing) + "."
    if study.incomplete:
        text += " Cells still running (their figures use the runs done so far): " + ", ".join(
            f"{c.condition.label()} ({c.finished}/{c.runs})" for c in study.incomplete) + "."
    return text


def _measure_rows(study: StudyAnalysis) -> list[list[str]]:
    rows = []
    for c in study.cells:
        m = c.measures
        reading = study.strategies.get(c.index)
        rows.append([c.condition.label(), f"{c.finished}/{c.runs}", _num(c.train_fitness), _num(c.test_fitness),
                     _num(c.nothing_fitness), _num(m.get("readings"), 2), _num(m.get("monitor_cost")),
                     _num(None if not m else 100 * m["pr_share"], 0), _num(m.get("pr_constant"), 2),
                     "–" if reading is None else reading.text])
    return rows


def family_counts(study: StudyAnalysis) -> list[tuple[str, dict[str, int], int]]:
    """Per cell: how many of its finished runs' best programs show each strategy family, and how many runs."""
    out = []
    for c in study.cells:
        runs = [r for r in study.runs if r["cell"] == c.index]
        out.append((c.condition.label(), {f: sum(f in r["families"] for r in runs) for f in STRATEGY_FAMILIES}, len(runs)))
    return out


def _family_rows(study: StudyAnalysis) -> list[list[str]]:
    return [[label, str(n)] + [str(counts[f]) for f in STRATEGY_FAMILIES] for label, counts, n in family_counts(study)]


FAMILY_NOTE = ("Every finished run's best program, read on the cell's test pairs: how many runs show each strategy "
               "family (a program can show several, e.g. DPR and passes beside).")


YARDSTICK_HEADER = ["cell", "nothing", "best baseline", "evolved", "Bayes policy", "Bayes gap ≤", "clairvoyant",
                    "evolved share", "margin: best run", "margin: median run", "judged: best / median", "train − test"]


def _error(se: float | None) -> str:
    return "" if se is None else f" ± {100 * se:.0f}"


def _yardstick_rows(study: StudyAnalysis) -> list[list[str]]:
    rows = []
    for c in study.cells:
        y = study.yardsticks.get(c.index)
        if y is None:
            continue
        best = y.best_baseline
        share = y.share(c.test_fitness) if c.test_fitness is not None else None
        margin = share_of_margin(c.test_fitness, y) if c.test_fitness is not None else None
        median = (float(np.median([share_of_margin(t, y) for t in c.test_fitness_runs]))
                  if c.test_fitness_runs else None)
        gap = c.train_fitness - c.test_fitness if c.test_fitness is not None and c.train_fitness is not None else None
        judged = study.judged.get(c.index)
        rows.append([c.condition.label(), _num(y.nothing), f"{_num(best.test_fitness)} ({best.family})",
                     _num(c.test_fitness), _num(y.bayes), _num(y.bounds.gap, 0), _num(y.clairvoyant),
                     "–" if share is None else f"{100 * share:.0f}%",
                     "–" if margin is None else f"{100 * margin:.0f}%" + _error(study.share_errors.get(c.index)),
                     "–" if median is None else f"{100 * median:.0f}%",
                     "–" if judged is None else f"{100 * judged[0]:.0f}% / {100 * judged[1]:.0f}%", _num(gap)])
    return rows


YARDSTICK_NOTE = ("Per cell, on the cell's test pairs: doing nothing; the best baseline family (each tuned by "
                  "exhaustive search over the programs a genome can express, on 150 training pairs drawn for the "
                  "cell, and the families compared on 150 choosing pairs of their own); the "
                  "evolved program (the cell's picked run, by reported fitness where it has one); the Bayes policy of the one-dimensional reduction, at most "
                  "'Bayes gap' below the Bayes-optimal policy (the distance between its simulated value and an "
                  "information-relaxation bound); and the clairvoyant bound no program can beat. The evolved share "
                  "is (evolved − nothing) / (Bayes − nothing); the margin shares are (evolved − nothing) / (best "
                  "baseline − nothing) for the best run (± one standard error of the per-pair differences from the "
                  "best baseline on the same test pairs) and the median over the cell's runs; 'judged' are the same "
                  f"two shares measured on {JUDGING_PAIRS} fresh pairs of the cell that no run or baseline saw (the "
                  "program, the best baseline and doing nothing on the same pairs: 30 test pairs cannot tell 95% of "
                  "a small margin from 50%); train − test is the best run's training fitness minus its test fitness. "
                  "The figure's left panel is the test pairs; its right panel the same programs judged on those "
                  "fresh pairs, each ± one standard error, with the median run: read a shortfall from the right.")


FAMILY_HEADER = ["cell", "runs", *STRATEGY_FAMILIES]
MEASURE_HEADER = ["cell", "runs", "train", "test", "nothing", "readings", "monitoring cost", "% under PR",
                  "PR constant", "strategy"]


def write_markdown(study: StudyAnalysis, path: Path) -> Path:
    e = study.experiment
    lines = [f"# {e.name}: results", "", e.description or "", "", _status_text(study), ""]
    header, rows = _table1(study)
    lines += ["## Strategy of each cell's best program (ours / paper's Table 1)", "", agreement_text(study), "",
              "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [row[0][0]] + [f"{ours} / {theirs}" if theirs else ours for ours, theirs in row[1:]]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "## Measures of each cell's best program on its test pairs", "",
              "| " + " | ".join(MEASURE_HEADER) + " |", "|" + "---|" * len(MEASURE_HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in _measure_rows(study)]
    lines += ["", "## Strategy families among all runs", "", FAMILY_NOTE, "",
              "| " + " | ".join(FAMILY_HEADER) + " |", "|" + "---|" * len(FAMILY_HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in _family_rows(study)]
    lines += ["", "## Yardsticks", ""]
    if study.yardsticks:
        lines += [YARDSTICK_NOTE, "", "| " + " | ".join(YARDSTICK_HEADER) + " |", "|" + "---|" * len(YARDSTICK_HEADER)]
        lines += ["| " + " | ".join(r) + " |" for r in _yardstick_rows(study)]
        lines += ["", "![yardsticks.png](yardsticks.png)"]
    else:
        lines.append("Not computed yet: run `monitorgp yardsticks`.")
    lines += ["", "## Two-way ANOVA of test fitness (every run's best program)", ""]
    if study.anova is None:
        lines.append(f"Not computed: {study.anova_note}.")
    else:
        lines += ["| effect | df | F | p | η² | partial η² |", "|---|---|---|---|---|---|"]
        for row in study.anova.rows:
            lines.append(f"| {row.effect} | {row.df:.0f} | {_num(row.F, 2)} | {_p(row.p)} | {_num(row.eta_sq, 3)} | "
                         f"{_num(row.partial_eta_sq, 3)} |")
        lines += ["", study.anova.reading, "", f"The paper: {paper.ANOVA}."]
    lines += ["", "## Hypotheses", ""]
    for h in study.hypotheses:
        lines.append(f"{h.number}. **{h.statement}** — {h.verdict}. {h.evidence} (The paper: {h.paper}.)")
    lines += ["", "## Figures", ""]
    for name in ("monitoring_cost.png", "pr_share.png", "fitness_interaction.png", "logbooks.png"):
        lines.append(f"![{name}]({name})")
    if study.atlas is not None:
        lines += ["", f"## Strategy atlas ({study.atlas.design.name})", ""]
        lines += [f"- {line}" for line in summary_lines(study.atlas)]
        lines += [""] + [f"![{name}]({name})" for name in ("atlas_phase.png", "atlas_evolution.png", "atlas_transfer.png")
                         if (path.parent / name).exists()]
    lines.append("")
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(alt)}"><figcaption>{html.escape(alt)}</figcaption></figure>'


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.6em; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
td .paper { color: #666; font-style: italic; display: block; }
pre { background: #f7f7f7; padding: 0.6em; font-size: 0.85em; overflow-x: auto; }
figure { margin: 1em 0; } img { max-width: 100%; } figcaption { font-size: 0.85em; color: #555; }
.missing { color: #a00; } .cells { display: grid; grid-template-columns: repeat(auto-fill, minmax(330px, 1fr)); gap: 1em; }
"""


def write_html(study: StudyAnalysis, path: Path, made: dict[str, Path]) -> Path:
    e = study.experiment
    esc = html.escape
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{esc(e.name)} — monitorgp report</title>",
             f"<style>{STYLE}</style></head><body>",
             f"<h1>{esc(e.name)}: monitoring strategies learned by genetic programming</h1>",
             f"<p>{esc(e.description)}</p>",
             f"<p class=\"{'missing' if study.missing or study.incomplete else ''}\">{esc(_status_text(study))}</p>"]
    header, rows = _table1(study)
    parts.append("<h2>Strategy of each cell's best program</h2><p>Ours (the run with the best training fitness, read by "
                 "the strategy reader), and in italics the paper's Table 1 entry.</p>")
    parts.append(f"<p>{esc(agreement_text(study))}</p>")
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = ""
    for row in rows:
        body += f"<tr><th>{esc(row[0][0])}</th>" + "".join(
            f"<td>{esc(ours)}" + (f"<span class=\"paper\">{esc(theirs)}</span>" if theirs else "") + "</td>"
            for ours, theirs in row[1:]) + "</tr>"
    parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
    parts.append("<h2>Measures</h2><p>Each cell's best program on the cell's test pairs; <em>nothing</em> is the fitness "
                 "of doing nothing on the same pairs.</p>")
    parts.append(_html_table(MEASURE_HEADER, _measure_rows(study)))
    parts.append(f"<h2>Strategy families among all runs</h2><p>{esc(FAMILY_NOTE)}</p>")
    parts.append(_html_table(FAMILY_HEADER, _family_rows(study)))
    parts.append("<h2>Yardsticks</h2>")
    if study.yardsticks:
        parts.append(f"<p>{esc(YARDSTICK_NOTE)}</p>")
        parts.append(_html_table(YARDSTICK_HEADER, _yardstick_rows(study)))
        parts.append(_img(made["yardsticks"], "Yardsticks per cell"))
    else:
        parts.append("<p class=\"missing\">Not computed yet: run <code>monitorgp yardsticks</code>.</p>")
    parts.append("<h2>Two-way ANOVA of test fitness</h2>")
    if study.anova is None:
        parts.append(f"<p class=\"missing\">Not computed: {esc(study.anova_note)}.</p>")
    else:
        parts.append(_html_table(["effect", "df", "sum of squares", "F", "p", "η²", "partial η²"], [
            [r.effect, f"{r.df:.0f}", _num(r.sum_sq, 0), _num(r.F, 2), _p(r.p), _num(r.eta_sq, 3), _num(r.partial_eta_sq, 3)]
            for r in study.anova.rows]))
        parts.append(f"<p>{esc(study.anova.reading)}</p><p>The paper: {esc(paper.ANOVA)}.</p>")
    parts.append("<h2>Hypotheses</h2><ol>")
    for h in study.hypotheses:
        parts.append(f"<li><strong>{esc(h.statement)}</strong> — {esc(h.verdict)}. {esc(h.evidence)} "
                     f"<em>The paper: {esc(h.paper)}.</em></li>")
    parts.append("</ol><h2>Figures</h2>")
    for key, alt in (("monitor_cost", "Monitoring cost by cell"), ("pr_share", "% of distance under PR by cell"),
                     ("fitness", "Cell means of test fitness: noise × distance"), ("logbooks", "Fitness over generations")):
        parts.append(_img(made[key], alt))
    if study.atlas is not None:
        parts.append(atlas_html(study.atlas, made, _img))
    parts.append("<h2>Each cell's best program</h2><div class=\"cells\">")
    for cell in study.cells:
        reading = study.strategies.get(cell.index)
        parts.append(f"<section><h3>{esc(cell.condition.label())}</h3>")
        if reading is None:
            parts.append("<p class=\"missing\">No finished run yet.</p></section>")
            continue
        parts.append(f"<p>{esc(reading.text)}; test fitness {esc(_num(cell.test_fitness))} "
                     f"(seed {esc(str(cell.best_seed))}). Effective program:</p><pre>{esc(reading.effective_program)}</pre>")
        key = f"trajectories_{cell.index}"
        if key in made:
            parts.append(_img(made[key], f"{cell.condition.label()}: trajectories on 3 test pairs"))
        parts.append("</section>")
    parts.append("</div></body></html>")
    path.write_text("".join(parts), encoding="utf-8")
    return path


def write_report(study: StudyAnalysis, out: Path) -> dict[str, Path]:
    """Write report.html, summary.md and every figure to ``out``; returns the paths."""
    made = write_figures(study, out)
    return {"html": write_html(study, out / "report.html", made), "markdown": write_markdown(study, out / "summary.md"),
            **made}
