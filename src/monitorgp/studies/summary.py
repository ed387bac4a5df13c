"""Per-cell summaries of an experiment read from the store."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..experiment import Experiment, Store, StoreError, pick_best_run, stored_experiment
from ..reading import trial_measures
from ..sim import Condition
from ..yardsticks import nothing_fitness as doing_nothing


@dataclass(frozen=True)
class CellSummary:
    index: int
    condition: Condition
    runs: int
    finished: int
    started: int  # unfinished runs with at least one stored generation
    best_run_id: int | None = None
    best_seed: int | None = None
    train_fitness: float | None = None  # of the best run by training fitness
    test_fitness: float | None = None  # that run's best program on the cell's test pairs
    nothing_fitness: float | None = None  # doing nothing on the same test pairs
    test_fitness_runs: list[float] = field(default_factory=list)  # every finished run's retest
    measures: dict[str, float] = field(default_factory=dict)
    best_program: str | None = None
    # The finished runs' cost: trials simulated and the commands they executed, each a mean per
    # run (None unless every finished run counted it). Commands are the model's count: a cost to
    # compare across machines, as no wall time can be.
    mean_trials: float | None = None
    mean_commands: float | None = None

    @property
    def complete(self) -> bool:
        return self.finished == self.runs


def select_experiment(store: Store, name: str | None = None) -> tuple[int, Experiment]:
    """The experiment ``name``, or the only one in the store (an atlas's own experiments aside)."""
    from ..atlas import is_atlas_experiment

    everything = store.experiments()
    found = [e for e in everything if not is_atlas_experiment(e["name"])] if name is None else everything
    if not found:
        raise StoreError(f"{store.path}: holds no experiment (run `monitorgp experiment` first)")
    if name is None:
        if len(found) > 1:
            names = ", ".join(e["name"] for e in found)
            raise StoreError(f"{store.path}: holds several experiments ({names}); choose one with --experiment")
        chosen = found[0]
    else:
        matches = [e for e in found if e["name"] == name]
        if not matches:
            names = ", ".join(e["name"] for e in found)
            raise StoreError(f"{store.path}: no experiment named {name!r} (stored: {names})")
        chosen = matches[0]
    return chosen["id"], stored_experiment(store, chosen)


def summarize(store: Store, experiment_id: int, experiment: Experiment) -> list[CellSummary]:
    by_cell: dict[int, list[Any]] = {}
    for cell, _replicate, record in store.experiment_runs(experiment_id):
        by_cell.setdefault(cell, []).append(record)
    out = []
    for cell in experiment.cells():
        records = by_cell.get(cell.index, [])
        done = [r for r in records if r.finished]
        started = sum(1 for r in records if not r.finished and store.progress(r.id) is not None)
        test_trials = cell.condition.test_trials(experiment.test_seed(cell), experiment.ga.test_pairs, experiment.sim)
        nothing_fitness = doing_nothing(test_trials, experiment.sim)
        if not done:
            out.append(CellSummary(cell.index, cell.condition, len(records), 0, started,
                                   nothing_fitness=nothing_fitness))
            continue
        best = pick_best_run(done)
        out.append(CellSummary(
            index=cell.index, condition=cell.condition, runs=len(records), finished=len(done),
            started=started, best_run_id=best.id, best_seed=best.definition["seed"],
            train_fitness=best.best_fitness, test_fitness=best.test_fitness,
            nothing_fitness=nothing_fitness, test_fitness_runs=[r.test_fitness for r in done],
            measures=trial_measures(store.retest(best.id)), best_program=best.best_program,
            mean_trials=_mean_if_counted([r.trials for r in done]),
            mean_commands=_mean_if_counted([r.commands for r in done]),
        ))
    return out


def _mean_if_counted(counts: list[int | None]) -> float | None:
    return None if not counts or None in counts else float(np.mean(counts))


def summary_rows(cells: list[CellSummary]) -> list[dict[str, Any]]:
    """Flat rows for tables and CSV export."""
    rows = []
    for c in cells:
        lo, hi = c.condition.distance
        m = c.measures
        rows.append({
            "cell": c.index, "noise": c.condition.noise, "distance_lo": lo, "distance_hi": hi,
            "runs": c.runs, "finished": c.finished, "best_run_id": c.best_run_id, "best_seed": c.best_seed,
            "train_fitness": c.train_fitness, "test_fitness": c.test_fitness,
            "nothing_fitness": c.nothing_fitness,
            "mean_test_fitness_runs": float(np.mean(c.test_fitness_runs)) if c.test_fitness_runs else None,
            "readings": m.get("readings"), "monitor_cost": m.get("monitor_cost"),
            "pr_share": m.get("pr_share"),
            "pr_constant": None if m.get("pr_constant") is None or math.isnan(m["pr_constant"]) else m["pr_constant"],
            "hits": m.get("hits"), "final_distance": m.get("final_distance"),
            "mean_trials": c.mean_trials, "mean_commands": c.mean_commands,
            "best_program": c.best_program,
        })
    return rows
