"""Reading an atlas: maps of the optimum, evolution on a subgrid, the transfer matrix, rules in words.

Everything here reads what ``monitorgp.atlas`` stored; only the evolved winners are traced again,
to read their strategy on their cell's test pairs (as the study report does). The atlas's figures,
tables and section of the report page are drawn by ``monitorgp.report.atlas``.

* **The optimum** of a point is its best tuned baseline family, chosen (as the yardsticks choose
  it, docs/yardsticks.md) by fitness on the point's choosing pairs (each family tuned on its
  training pairs); its *lead* is how far that family's fitness there is above the runner-up
  family's. Beside it: the Bayes policy's value.
* **Evolution** on the subgrid: the class of the strategy the cell's best run shows (the paper's
  classes: proportional, check, no monitoring, periodic) against the optimum's class, and the
  share of the margin (best tuned baseline − doing nothing) the best and the median run reach.
* **Transfer**: each cell's evolved winner and best tuned program scored on every cell's test
  pairs, as a share of that cell's margin.
* **Rules**: for each family optimal somewhere, the simple region (up to one bound on each of
  w, distance and monitoring cost) that best separates its points from the others, with the
  number of grid points it gets right. A rule is stated only where it beats both "never" and
  "always", for a family best at 3% of the points at least.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..atlas import AtlasDesign, find_experiment, transfer_sources
from ..experiment import Store, pick_best_run
from ..language import parse_program
from ..reading import read_strategy
from ..sim import trace
from ..yardsticks import CellYardsticks
from . import paper
from .margin import share_of_margin


@dataclass(frozen=True)
class PhasePoint:
    cost: float
    noise: float
    distance: tuple[float, float]
    family: str
    runner_up: str
    lead: float  # fitness of the best family − the runner-up's, on the choosing pairs
    best_test: float
    nothing: float
    bayes: float

    @property
    def midpoint(self) -> float:
        return (self.distance[0] + self.distance[1]) / 2

    def row(self) -> dict[str, Any]:
        return {"monitor_cost": self.cost, "noise": self.noise, "distance_lo": self.distance[0],
                "distance_hi": self.distance[1], "family": self.family, "class": paper.baseline_class(self.family),
                "runner_up": self.runner_up, "lead": round(self.lead, 2), "best_test": round(self.best_test, 2),
                "nothing": round(self.nothing, 2), "bayes": round(self.bayes, 2)}


@dataclass(frozen=True)
class EvolvedPoint:
    noise: float
    distance: tuple[float, float]
    optimum_family: str
    evolved_strategy: str  # the strategy reader's text for the best run's program
    evolved_class: str | None
    best_share: float
    median_share: float
    runs: int

    @property
    def optimum_class(self) -> str:
        return paper.baseline_class(self.optimum_family)

    @property
    def found(self) -> bool:
        """Evolution found the optimum's class and at least 95% of the margin."""
        return self.evolved_class == self.optimum_class and self.best_share >= 0.95

    def row(self) -> dict[str, Any]:
        return {"noise": self.noise, "distance_lo": self.distance[0], "distance_hi": self.distance[1],
                "optimum_family": self.optimum_family, "optimum_class": self.optimum_class,
                "evolved_strategy": self.evolved_strategy, "evolved_class": self.evolved_class,
                "best_share": round(self.best_share, 3), "median_share": round(self.median_share, 3),
                "runs": self.runs, "found": self.found}


@dataclass(frozen=True)
class Transfer:
    cells: list[str]  # labels of the source experiment's cells
    evolved: np.ndarray  # (source cell, target cell): share of the target's margin
    tuned: np.ndarray
    tuned_families: list[str]
    distances: list[tuple[float, float]] = field(default_factory=list)  # each cell's distance range

    def sentence(self) -> str:
        return transfer_sentence(self)


@dataclass(frozen=True)
class Rule:
    family: str
    conditions: list[tuple[str, str, float]]  # (feature, "≤" or "≥", bound)
    correct: int
    total: int
    positives: int  # points where the family is optimal
    covered: int  # of them, inside the region

    @property
    def text(self) -> str:
        names = {"noise": "w", "distance": "d", "cost": "monitoring cost"}
        region = " and ".join(f"{names[f]} {op} {v:g}" for f, op, v in self.conditions)
        return (f"{self.family} is best when {region}: right at {self.correct} of {self.total} points "
                f"({self.covered} of its {self.positives} points inside)")


@dataclass
class AtlasReading:
    design: AtlasDesign
    phase: list[PhasePoint]
    evolved: list[EvolvedPoint]
    transfer: Transfer | None
    rules: list[Rule] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)  # what is not computed yet, in words

    def phase_rows(self) -> list[dict[str, Any]]:
        return [p.row() for p in self.phase]


# ----------------------------------------------------------------------------- reading

def _phase_point(cost: float, y: CellYardsticks) -> PhasePoint:
    # The best tuned program of each family, on the choosing pairs (several per family can be stored).
    best: dict[str, Any] = {}
    for b in y.baselines:
        if b.family not in best or b.selection_fitness > best[b.family].selection_fitness:
            best[b.family] = b
    ranked = sorted(best.values(), key=lambda b: -b.selection_fitness)
    runner_up = ranked[1] if len(ranked) > 1 else ranked[0]
    return PhasePoint(cost, y.noise, tuple(y.distance), ranked[0].family, runner_up.family,
                      ranked[0].selection_fitness - runner_up.selection_fitness, ranked[0].test_fitness, y.nothing, y.bayes)


def read_atlas(store: Store, design: AtlasDesign) -> AtlasReading:
    """Everything the atlas's figures and tables show, from what the store holds so far."""
    phase: list[PhasePoint] = []
    missing: list[str] = []
    for experiment in design.phases():
        found = find_experiment(store, experiment.name)
        stored = store.yardsticks(found[0]) if found is not None else {}
        cells = experiment.cells()
        phase.extend(_phase_point(experiment.sim.monitor_cost, CellYardsticks.from_dict(stored[c.index]))
                     for c in cells if c.index in stored)
        if len(stored) < len(cells):
            missing.append(f"{experiment.name}: {len(cells) - len(stored)} of {len(cells)} points")
    evolved = _read_evolution(store, design, missing)
    transfer = _read_transfer(store, design, missing)
    return AtlasReading(design, phase, evolved, transfer, find_rules(phase), missing)


def _read_evolution(store: Store, design: AtlasDesign, missing: list[str]) -> list[EvolvedPoint]:
    experiment = design.evolution()
    found = find_experiment(store, experiment.name)
    if found is None:
        missing.append(f"{experiment.name}: not started")
        return []
    experiment_id = found[0]
    yardsticks = store.yardsticks(experiment_id)
    by_cell: dict[int, list] = {}
    unfinished = 0
    for index, _replicate, record in store.experiment_runs(experiment_id):
        if record.finished:
            by_cell.setdefault(index, []).append(record)
        else:
            unfinished += 1
    if unfinished:
        missing.append(f"{experiment.name}: {unfinished} of {len(experiment.runs())} runs")
    out = []
    for cell in experiment.cells():
        records = by_cell.get(cell.index)
        if not records or cell.index not in yardsticks:
            continue
        y = CellYardsticks.from_dict(yardsticks[cell.index])
        best = pick_best_run(records)
        genome = parse_program(best.best_program, f"run {best.id}", experiment.sim.language)
        trials = cell.condition.test_trials(experiment.test_seed(cell), experiment.ga.test_pairs, experiment.sim)
        reading = read_strategy(genome, trials, experiment.sim, trace(genome, trials, experiment.sim))
        shares = [share_of_margin(r.test_fitness, y) for r in records]
        out.append(EvolvedPoint(cell.condition.noise, cell.condition.distance, y.best_baseline.family, reading.text,
                                paper.reader_class(reading.families), share_of_margin(best.test_fitness, y),
                                float(np.median(shares)), len(records)))
    return out


def _read_transfer(store: Store, design: AtlasDesign, missing: list[str]) -> Transfer | None:
    source = find_experiment(store, design.transfer_experiment)
    if source is None:
        missing.append(f"transfer: no experiment {design.transfer_experiment!r} in the store "
                       f"(run `monitorgp reproduce{' --quick' if design.transfer_experiment == 'quick' else ''}` first)")
        return None
    experiment_id, experiment = source
    definition = transfer_sources(store, experiment_id, experiment)
    data = store.optimum(definition) if definition is not None else None
    if data is None:
        missing.append(f"transfer: experiment {design.transfer_experiment!r} is not finished, or the atlas has not "
                       f"scored it yet")
        return None
    yardsticks = {i: CellYardsticks.from_dict(d) for i, d in store.yardsticks(experiment_id).items()}
    cells = experiment.cells()

    def shares(matrix: list[list[float]]) -> np.ndarray:
        return np.array([[share_of_margin(f, yardsticks[c.index]) for f, c in zip(row, cells, strict=True)]
                         for row in matrix])

    return Transfer([c.condition.label() for c in cells], shares(data["evolved"]), shares(data["tuned"]),
                    definition["tuned_families"], [c.condition.distance for c in cells])


def transfer_sentence(transfer: Transfer) -> str:
    """Which programs are robust (a high share of the margin everywhere) and which over-fit."""
    def summary(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        off = matrix.copy()
        np.fill_diagonal(off, np.nan)
        return np.nanmedian(off, axis=1), np.diag(matrix)

    parts = []
    for label, matrix in (("evolved winners", transfer.evolved), ("best tuned programs", transfer.tuned)):
        elsewhere, own = summary(matrix)
        order = np.argsort(-elsewhere, kind="stable")
        robust = [transfer.cells[i] for i in order if elsewhere[i] >= 0.75]
        overfit = [transfer.cells[i] for i in order if own[i] >= 0.75 and elsewhere[i] < 0.25]
        text = (f"Of the {label}, {len(robust)} of {len(transfer.cells)} keep a median ≥ 75% of the margin on the "
                f"other cells")
        text += f" (most robust: {', '.join(robust[:3])})" if robust else ""
        text += (f"; {len(overfit)} reach ≥ 75% at home but a median < 25% elsewhere ({', '.join(overfit[:3])})"
                 if overfit else "; none reaches 75% at home while falling below 25% elsewhere")
        text += f"; the median share off the diagonal is {np.nanmedian(elsewhere):.2f}"
        same, other = _by_range(transfer, matrix)
        if same is not None and other is not None:
            text += (f" ({same:.2f} on the other noise levels of the same distance range, {other:.2f} on other "
                     f"ranges)")
        parts.append(text + ".")
    return " ".join(parts)


def _by_range(transfer: Transfer, matrix: np.ndarray) -> tuple[float | None, float | None]:
    """Median off-diagonal share on cells of the same distance range as the source, and on others."""
    if len(transfer.distances) != len(transfer.cells):
        return None, None
    n = len(transfer.cells)
    same = [matrix[i, j] for i in range(n) for j in range(n) if i != j and transfer.distances[i] == transfer.distances[j]]
    other = [matrix[i, j] for i in range(n) for j in range(n) if transfer.distances[i] != transfer.distances[j]]
    return (float(np.median(same)) if same else None), (float(np.median(other)) if other else None)


# ----------------------------------------------------------------------------- rules

#: A family gets a rule only if it is best at this share of the points (and at 3 at least).
MIN_RULE_SHARE = 0.03


def find_rules(phase: list[PhasePoint], max_conditions: int = 3) -> list[Rule]:
    """Per family optimal at enough points: the region of at most one bound per feature that classifies
    the most points right (the family there, another elsewhere); ties go to fewer bounds."""
    if not phase:
        return []
    features = {"noise": np.array([p.noise for p in phase]), "distance": np.array([p.midpoint for p in phase]),
                "cost": np.array([p.cost for p in phase])}
    # A distance bound is stated by the ranges' edges: "d ≤ 4.8" keeps the ranges ending by 4.8.
    lows = {p.midpoint: p.distance[0] for p in phase}
    highs = {p.midpoint: p.distance[1] for p in phase}
    # Atomic bounds: feature ≤ v or ≥ v, v a grid value (the bounds that matter on this grid).
    atoms = []
    for name, values in features.items():
        grid = np.unique(values)
        if len(grid) < 2:
            continue
        for v in grid[:-1]:
            atoms.append(((name, "≤", float(highs[v] if name == "distance" else v)), values <= v))
        for v in grid[1:]:
            atoms.append(((name, "≥", float(lows[v] if name == "distance" else v)), values >= v))
    families = [p.family for p in phase]
    rules = []
    # A region drawn round one or two points is an anecdote, not a rule.
    least = max(3, int(np.ceil(MIN_RULE_SHARE * len(phase))))
    for family in sorted(set(families), key=lambda f: (-families.count(f), f)):
        if families.count(family) < least:
            continue
        target = np.array([f == family for f in families])
        never = int((~target).sum())
        best: tuple[int, int, list, np.ndarray] | None = None
        for size in range(1, max_conditions + 1):
            for combo in itertools.combinations(atoms, size):
                if len({c[0][0] for c in combo}) < size:
                    continue  # one bound per feature
                inside = np.logical_and.reduce([mask for _, mask in combo])
                correct = int((inside == target).sum())
                if best is None or correct > best[0]:
                    best = (correct, size, [c[0] for c in combo], inside)
        # Stated only if it beats both trivial rules: "never" and "always".
        if best is not None and best[0] > max(never, int(target.sum())):
            inside = best[3]
            rules.append(Rule(family, best[2], best[0], len(phase), int(target.sum()), int((inside & target).sum())))
    return rules


# ----------------------------------------------------------------------------- words

def summary_lines(reading: AtlasReading) -> list[str]:
    """A short reading of the atlas, one sentence a line (plain text; callers escape it)."""
    lines = []
    if reading.phase:
        counts: dict[str, int] = {}
        for p in reading.phase:
            counts[p.family] = counts.get(p.family, 0) + 1
        ranked = ", ".join(f"{f} {n}" for f, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))
        lines.append(f"Best tuned family at the {len(reading.phase)} grid points: {ranked}.")
        close = sum(p.lead < 5 for p in reading.phase)
        lines.append(f"At {close} of them the runner-up family is within 5 fitness points (a near tie).")
    for rule in reading.rules:
        lines.append(rule.text + ".")
    if reading.evolved:
        found = sum(p.found for p in reading.evolved)
        same = sum(p.evolved_class == p.optimum_class for p in reading.evolved)
        lines.append(f"Evolution: at {same} of {len(reading.evolved)} subgrid points the best run shows the optimum's "
                     f"class; at {found} it also reaches 95% of the margin; median of the best-run shares "
                     f"{np.median([p.best_share for p in reading.evolved]):.2f}.")
    if reading.transfer is not None:
        lines.append(reading.transfer.sentence())
    for item in reading.missing:
        lines.append(f"Not computed yet: {item}.")
    return lines


# ----------------------------------------------------------------------------- the stored atlas

def stored_design(store: Store) -> AtlasDesign | None:
    """The atlas the store holds (the full one if both are there), rebuilt from its experiments."""
    from ..atlas import ATLAS_NAMES, design_from_experiments

    for name in ATLAS_NAMES:
        design = design_from_experiments(name, store.experiments())
        if design is not None:
            return design
    return None
