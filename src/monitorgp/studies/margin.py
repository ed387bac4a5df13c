"""Does evolution reach the best known strategy? Shares of each cell's margin.

A cell's *margin* is what can be gained over doing nothing by the best known strategy: the test
fitness of its best tuned baseline (the family chosen by training fitness, docs/yardsticks.md)
minus the test fitness of doing nothing. A run's *share* is its best program's test fitness minus
doing nothing, over the margin: 1 means it matches the best tuned baseline, 0 that it is no
better than standing still. Judged per cell:

* the best run (by training fitness, the paper's protocol) reaches ``best_target`` of the margin;
* the median run reaches ``median_target`` of it;
* the winners' train − test gap is reported (a large gap: programs that fit their pairs).

With 30 test pairs a share is itself uncertain where the margin is small: its *standard error*
is that of the per-pair differences between the best run and the best tuned baseline on the same
pairs (the baseline is re-simulated on them; the run's per-pair fitness is its stored retest),
over the margin. It is reported beside the share; it never changes the criterion.

Where the margin is a few tens of points, 30 test pairs cannot tell a program at the optimum
from one at half of it. So each run's share is also *judged* on many fresh pairs of the cell
(``JUDGING_PAIRS`` of their own stream, seeded by the cell's test seed; no run or tuned baseline
sees them): the run's program, the best tuned baseline and doing nothing are simulated on the
same pairs. The judged shares say how good the programs are; the criterion is counted on the
test pairs, as the criterion states it, and on the judging pairs beside it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..experiment import Experiment, Store, pick_best_run
from ..sim import Condition
from ..yardsticks import CellYardsticks, score, share

BEST_TARGET = 0.95
MEDIAN_TARGET = 0.75
JUDGING_PAIRS = 5000


@dataclass(frozen=True)
class JudgedValues:
    """A cell's programs judged on its judging pairs: mean fitness and standard error of each."""

    nothing: tuple[float, float]
    baseline: tuple[float, float]
    runs: list[tuple[float, float]]
    picked: int = 0  # the index in ``runs`` of the run the cell picks

    @property
    def median_run(self) -> float:
        return float(np.median([mean for mean, _ in self.runs]))


@dataclass(frozen=True)
class CellMargin:
    condition: Condition
    nothing: float
    best_baseline: float
    best_family: str
    shares: list[float]  # every finished run's share, in replicate order
    best_share: float  # the share of the run best by training fitness
    best_train: float
    best_test: float
    best_share_se: float | None = None  # standard error of best_share over the paired test pairs
    # Each run's share judged on the judging pairs (same order as ``shares``), and the judged share
    # of the run best by training fitness (None: not judged).
    judged_shares: list[float] | None = None
    judged_best_share: float | None = None
    # The judged fitness themselves, each with its standard error over the judging pairs: doing
    # nothing, the best tuned baseline, and every run in replicate order (None: not judged).
    judged_values: JudgedValues | None = None

    @property
    def margin(self) -> float:
        return self.best_baseline - self.nothing

    @property
    def median_share(self) -> float:
        return float(np.median(self.shares))

    @property
    def judged_median_share(self) -> float | None:
        return None if self.judged_shares is None else float(np.median(self.judged_shares))

    @property
    def gap(self) -> float:
        """Train − test fitness of the cell's best run."""
        return self.best_train - self.best_test

    def row(self) -> dict[str, Any]:
        return {
            "cell": self.condition.label(), "runs": len(self.shares), "nothing": round(self.nothing, 1),
            "best_baseline": round(self.best_baseline, 1), "best_family": self.best_family,
            "best_test": round(self.best_test, 1), "best_share": round(self.best_share, 3),
            "best_share_se": None if self.best_share_se is None else round(self.best_share_se, 3),
            "median_share": round(self.median_share, 3), "train_test_gap": round(self.gap, 1),
            "shares": [round(s, 3) for s in self.shares],
            **({} if self.judged_shares is None else {
                "judged_best_share": round(self.judged_best_share, 3),
                "judged_median_share": round(self.judged_median_share, 3),
                "judged_shares": [round(s, 3) for s in self.judged_shares]}),
        }


def share_of_margin(test_fitness: float, yardsticks: CellYardsticks) -> float:
    """A test fitness's share of the cell's best-baseline margin (yardsticks.share's rule)."""
    return share(test_fitness, yardsticks.nothing, yardsticks.best_baseline.test_fitness)


def share_standard_error(evolved: np.ndarray, baseline: np.ndarray, margin: float) -> float | None:
    """Standard error of a share of ``margin`` measured on paired pairs: the standard error of the
    per-pair differences evolved − baseline, over the margin (None: no margin, or under 2 pairs)."""
    evolved, baseline = np.asarray(evolved, dtype=float), np.asarray(baseline, dtype=float)
    if margin <= 0 or len(evolved) < 2 or evolved.shape != baseline.shape:
        return None
    return float(np.std(evolved - baseline, ddof=1) / np.sqrt(len(evolved)) / margin)


def best_share_error(store: Store, record, yardsticks: CellYardsticks, experiment: Experiment, cell) -> float | None:
    """The standard error of one run's share, from its stored retest and the best tuned baseline
    re-simulated on the same test pairs."""
    evolved = [row["fitness"] for row in store.retest(record.id)]
    trials = cell.condition.test_trials(experiment.test_seed(cell), experiment.ga.test_pairs, experiment.sim)
    baseline = score([yardsticks.best_baseline.program], trials, experiment.sim, threads=1).per_trial[0]
    return share_standard_error(np.array(evolved), baseline, yardsticks.best_baseline.test_fitness - yardsticks.nothing)


def judged_shares(programs: list[str], yardsticks: CellYardsticks, experiment: Experiment, cell,
                  pairs: int = JUDGING_PAIRS) -> list[float]:
    return judged_margin(programs, yardsticks, experiment, cell, pairs)[0]


def judged_margin(programs: list[str], yardsticks: CellYardsticks, experiment: Experiment, cell,
                  pairs: int = JUDGING_PAIRS) -> tuple[list[float], JudgedValues]:
    """The share of the margin of each program, judged on ``pairs`` judging pairs of the cell:
    (program − doing nothing) / (best tuned baseline − doing nothing), all on the same pairs."""
    from ..sim import JUDGING_STREAM

    # Judging pairs of the cell's test seed (those of `monitorgp judge` are of the condition alone,
    # Condition.judging_trials): the shares against the best baseline in the report.
    trials = cell.condition.trials(experiment.test_seed(cell), pairs, experiment.sim, stream=JUDGING_STREAM)
    judged = score([*programs, yardsticks.best_baseline.program], trials, experiment.sim)
    evolved, baseline, nothing = judged.fitness[:-1], judged.fitness[-1], judged.nothing

    def error(row: np.ndarray) -> float:
        return float(np.std(row, ddof=1) / np.sqrt(len(row))) if len(row) > 1 else 0.0

    values = JudgedValues(nothing=(nothing, error(judged.nothing_per_trial)),
                          baseline=(float(baseline), error(judged.per_trial[-1])),
                          runs=[(float(f), error(row)) for f, row in zip(evolved, judged.per_trial[:-1], strict=True)])
    if baseline - nothing <= 0:  # as share_of_margin: nothing to gain, so not worse is everything
        return [1.0 if f >= nothing else 0.0 for f in evolved], values
    return [float(f) for f in (evolved - nothing) / (baseline - nothing)], values


def cell_margins(store: Store, experiment_id: int, experiment: Experiment,
                 judging_pairs: int = JUDGING_PAIRS) -> list[CellMargin]:
    """Per cell with yardsticks and at least one finished run, the shares of its runs (judged on
    ``judging_pairs`` fresh pairs as well, unless 0)."""
    yardsticks = {cell: CellYardsticks.from_dict(data) for cell, data in store.yardsticks(experiment_id).items()}
    runs = store.finished_runs(experiment_id)
    out = []
    for cell in experiment.cells():
        y = yardsticks.get(cell.index)
        records = runs.get(cell.index, [])
        if y is None or not records:
            continue
        best = pick_best_run(records)
        judged, values = (judged_margin([r.best_program for r in records], y, experiment, cell, judging_pairs)
                          if judging_pairs else (None, None))
        out.append(CellMargin(
            condition=cell.condition, nothing=y.nothing, best_baseline=y.best_baseline.test_fitness,
            best_family=y.best_baseline.family, shares=[share_of_margin(r.test_fitness, y) for r in records],
            best_share=share_of_margin(best.test_fitness, y), best_train=best.best_fitness, best_test=best.test_fitness,
            best_share_se=best_share_error(store, best, y, experiment, cell),
            judged_shares=judged, judged_best_share=None if judged is None else judged[records.index(best)],
            judged_values=None if values is None else replace(values, picked=records.index(best)),
        ))
    return out


def verdict(margins: list[CellMargin], best_target: float = BEST_TARGET,
            median_target: float = MEDIAN_TARGET) -> dict[str, Any]:
    """How many cells meet each part of the success criterion."""
    return {
        "cells": len(margins),
        "best_run_reaches": sum(m.best_share >= best_target for m in margins),
        "median_run_reaches": sum(m.median_share >= median_target for m in margins),
        "best_target": best_target, "median_target": median_target,
        "mean_best_share": round(float(np.mean([m.best_share for m in margins])), 3) if margins else None,
        "mean_median_share": round(float(np.mean([m.median_share for m in margins])), 3) if margins else None,
        # Reported beside the criterion, never instead of it: cells whose best run falls short of
        # the target by less than two standard errors of its share (the test pairs cannot tell).
        "best_run_short_within_two_se": sum(m.best_share < best_target and m.best_share_se is not None
                                            and best_target - m.best_share < 2 * m.best_share_se for m in margins),
        # The same two counts with every share judged on the judging pairs (beside, never instead).
        **({} if not margins or any(m.judged_shares is None for m in margins) else {
            "judged_best_run_reaches": sum(m.judged_best_share >= best_target for m in margins),
            "judged_median_run_reaches": sum(m.judged_median_share >= median_target for m in margins)}),
    }
