"""Judging a GA setting: does evolution find the monitoring strategies? (docs/calibration.md)

For each target cell and each run, the run's best program is retested on the cell's test pairs
and read by the strategy reader. A run *succeeds* when its best program

* monitors more than once (more than one range reading on at least half the test trials),
* is read as PR, DPR or PR² (proportional reduction or a close variant), and
* scores at least the best tuned PR baseline's test fitness minus 2% of that baseline's margin
  over doing nothing.

A cell succeeds when its best run by training fitness (best of the seeds, as in the paper)
succeeds. At w = 0 the criterion is instead that the best program reads exactly once on short paths.

Leaks. A winner that takes no range reading can only use the prior. Its share of test trials that
end within 0.5 of the goal must not exceed what the best fixed-length blind approach achieves on
the same trials; more would mean information reaches it through another channel.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..experiment import Experiment, Store
from ..language import parse_program
from ..reading import read_strategy
from ..sim import Condition, Trials, trace
from ..yardsticks import concat, nothing_fitness, tune

PR_FAMILIES = ("PR", "DPR", "PR²")


@dataclass(frozen=True)
class RunVerdict:
    run_id: int
    seed: int
    train_fitness: float
    test_fitness: float
    strategy: str
    readings: float
    several_readings: bool
    pr_like: bool
    good_enough: bool
    reads_once: bool
    leak: bool

    @property
    def success(self) -> bool:
        return self.several_readings and self.pr_like and self.good_enough


@dataclass(frozen=True)
class CellVerdict:
    condition: Condition
    pr_baseline: float
    nothing: float
    threshold: float
    check_baseline: float  # the noise-free rival of PR at short range (docs/yardsticks.md)
    runs: list[RunVerdict] = field(default_factory=list)

    @property
    def best(self) -> RunVerdict:
        return max(self.runs, key=lambda r: (r.train_fitness, -r.run_id))

    @property
    def successes(self) -> int:
        return sum(r.success for r in self.runs)

    @property
    def success(self) -> bool:
        if self.condition.noise == 0:
            return self.best.reads_once
        return self.best.success

    @property
    def leaks(self) -> int:
        return sum(r.leak for r in self.runs)


def blind_share_within(trials: Trials, radius: float = 0.5, step: float = 0.1) -> float:
    """The largest share of trials any fixed-length straight approach ends within ``radius`` of the goal."""
    d = trials.pairs.start_distance
    best = 0.0
    for n in range(int(np.ceil(d.max() / step)) + 1):
        remaining = d - n * step
        best = max(best, float(np.mean((remaining > 0) & (remaining < radius))))
    return best


def judge_cell(store: Store, experiment_id: int, experiment: Experiment, cell_index: int) -> CellVerdict:
    cell = experiment.cells()[cell_index]
    sim, ga = experiment.sim, experiment.ga
    test = cell.condition.test_trials(experiment.test_seed(cell), ga.test_pairs, sim)
    train = concat([cell.condition.trials(experiment.run_seed(cell, r), ga.training_pairs, sim)
                    for r in range(experiment.seeds_per_cell)])
    baseline = tune("PR", train, test, sim, cell.condition.distance, threads=1)
    check = tune("check", train, test, sim, cell.condition.distance, threads=1)
    nothing = nothing_fitness(test, sim)
    threshold = baseline.test_fitness - 0.02 * (baseline.test_fitness - nothing)
    blind_limit = blind_share_within(test, 0.5, sim.step_length)
    verdicts = []
    for index, _replicate, record in store.experiment_runs(experiment_id):
        if index != cell_index or not record.finished:
            continue
        genome = parse_program(record.best_program)
        traced = trace(genome, test, sim)
        reading = read_strategy(genome, test, sim, traced)
        counts = np.array([t.measures["readings"] for t in traced])
        # Touching the goal is a hit, not information: only trials that end close without contact count.
        close = np.array([t.measures["final_distance"] < 0.5 and t.measures["hits"] == 0 for t in traced])
        blind = counts == 0
        leak = bool(blind.all() and close.mean() > blind_limit + 1e-9)
        verdicts.append(RunVerdict(
            run_id=record.id, seed=record.definition["seed"], train_fitness=record.best_fitness,
            test_fitness=record.test_fitness, strategy=reading.text, readings=float(counts.mean()),
            several_readings=bool(np.mean(counts > 1) >= 0.5),
            pr_like=any(f in PR_FAMILIES for f in reading.families),
            good_enough=record.test_fitness >= threshold,
            reads_once=bool(np.mean(counts == 1) >= 0.5), leak=leak,
        ))
    return CellVerdict(cell.condition, baseline.test_fitness, nothing, threshold, check.test_fitness, verdicts)


def judge(store: Store, experiment_id: int, experiment: Experiment) -> list[CellVerdict]:
    return [judge_cell(store, experiment_id, experiment, cell.index) for cell in experiment.cells()]


def verdict_rows(verdicts: list[CellVerdict]) -> list[dict[str, Any]]:
    rows = []
    for v in verdicts:
        best = v.best
        rows.append({
            "cell": v.condition.label(), "cell_success": v.success,
            "seeds_succeeding": v.successes, "seeds": len(v.runs),
            "best_strategy": best.strategy, "best_readings": round(best.readings, 2),
            "best_test": round(best.test_fitness, 1), "pr_baseline": round(v.pr_baseline, 1),
            "threshold": round(v.threshold, 1), "nothing": round(v.nothing, 1),
            "check_baseline": round(v.check_baseline, 1), "leaks": v.leaks,
        })
    return rows
