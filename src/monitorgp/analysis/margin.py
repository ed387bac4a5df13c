"""Does evolution reach the best known strategy? Shares of each cell's margin (issue 15).

A cell's *margin* is what can be gained over doing nothing by the best known strategy: the test
fitness of its best tuned baseline (the family chosen by training fitness, docs/yardsticks.md)
minus the test fitness of doing nothing. A run's *share* is its best program's test fitness minus
doing nothing, over the margin: 1 means it matches the best tuned baseline, 0 that it is no
better than standing still. Judged per cell:

* the best run (by training fitness, the paper's protocol) reaches ``best_target`` of the margin;
* the median run reaches ``median_target`` of it;
* the winners' train − test gap is reported (a large gap: programs that fit their pairs).

Everything here reads the store (runs and yardsticks); nothing is simulated.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..experiment import Experiment, Store
from ..sim import Condition
from ..yardsticks import CellYardsticks

BEST_TARGET = 0.95
MEDIAN_TARGET = 0.75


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

    @property
    def margin(self) -> float:
        return self.best_baseline - self.nothing

    @property
    def median_share(self) -> float:
        return float(np.median(self.shares))

    @property
    def gap(self) -> float:
        """Train − test fitness of the cell's best run."""
        return self.best_train - self.best_test

    def row(self) -> dict[str, Any]:
        return {
            "cell": self.condition.label(), "runs": len(self.shares), "nothing": round(self.nothing, 1),
            "best_baseline": round(self.best_baseline, 1), "best_family": self.best_family,
            "best_test": round(self.best_test, 1), "best_share": round(self.best_share, 3),
            "median_share": round(self.median_share, 3), "train_test_gap": round(self.gap, 1),
            "shares": [round(s, 3) for s in self.shares],
        }


def share_of_margin(test_fitness: float, yardsticks: CellYardsticks) -> float:
    margin = yardsticks.best_baseline.test_fitness - yardsticks.nothing
    # A margin of zero or less: nothing beats standing still; any program not worse is at 100%.
    if margin <= 0:
        return 1.0 if test_fitness >= yardsticks.nothing else 0.0
    return (test_fitness - yardsticks.nothing) / margin


def cell_margins(store: Store, experiment_id: int, experiment: Experiment) -> list[CellMargin]:
    """Per cell with yardsticks and at least one finished run, the shares of its runs."""
    yardsticks = {cell: CellYardsticks.from_dict(data) for cell, data in store.yardsticks(experiment_id).items()}
    runs: dict[int, list] = {}
    for index, replicate, record in store.experiment_runs(experiment_id):
        if record.finished and record.test_fitness is not None:
            runs.setdefault(index, []).append((replicate, record))
    out = []
    for cell in experiment.cells():
        y = yardsticks.get(cell.index)
        records = [record for _, record in sorted(runs.get(cell.index, []), key=lambda item: item[0])]
        if y is None or not records:
            continue
        best = max(records, key=lambda r: (r.best_fitness, -r.id))
        out.append(CellMargin(
            condition=cell.condition, nothing=y.nothing, best_baseline=y.best_baseline.test_fitness,
            best_family=y.best_baseline.family, shares=[share_of_margin(r.test_fitness, y) for r in records],
            best_share=share_of_margin(best.test_fitness, y), best_train=best.best_fitness, best_test=best.test_fitness,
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
    }
