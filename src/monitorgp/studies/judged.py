"""The criterion, judged: each cell's runs against the best program known for the cell.

A share of the *best tuned baseline's* margin (studies.margin) is a weak yardstick where evolved
programs beat every tuned family, and a share counted on 30 test pairs cannot tell a program at
the optimum from one well below it. Here every program is judged on ``JUDGING_PAIRS`` fresh pairs
of the cell — the judging stream, seeded by the condition alone, so that no run, no tuning and no
experiment saw them and every setting is judged on the same pairs:

* the *best known program* of a cell is the best, on the cell's *choosing pairs* (as many fresh
  pairs again, of the condition's seed on a stream of their own), of its tuned baselines (the
  families of the cell's stored yardsticks, which are limited to what a genome can express) and of
  every finished run stored for the same condition and model, under any GA setting; the judging
  pairs then measure it, as they measure every run;
* the *best known margin* is the best known program's fitness minus doing nothing's;
* a run's *share* is its program's fitness minus doing nothing, over that margin;
* the *picked run* is the one the cell picks (experiment.pick_best_run: by the reported fitness
  where the runs measured one, else by training fitness); the *median run* is the median share.

Each share carries its standard error: that of the per-pair differences between the run's program
and the best known program on the same pairs, over the margin. The honesty of the picking fitness
is the mean over cells of (picking fitness − judged fitness) of the picked run, with its standard
error: a fitness that a lucky fit inflates shows as a mean well above 0.

Why the best known is chosen on pairs of its own: chosen on the judging pairs, the bar would be
the largest of a hundred or more noisy means on the very pairs that measure it — the winner's
curse. Measured on the region of docs/calibration.md (12 cells, 130–170 distinct programs a cell,
5000 pairs), that flattered the bar by up to 8.4 points, 7% of the cell's margin, where many
programs are nearly as good; and it made every share smaller, never larger. Chosen apart, the
best known program may be beaten on the judging pairs by a run (a share above 1), and a cell's
``best_on_judging`` says what the flattered bar would have read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..config import to_dict
from ..experiment import Experiment, Store, pick_best_run
from ..sim import Condition

JUDGING_PAIRS = 5000
PICKED_TARGET = 0.95
MEDIAN_TARGET = 0.85
PICKED_FLOOR = 0.80
def judging_seed(condition: Condition) -> int:
    """The judging pairs' seed: of the condition alone, the same for every experiment and setting
    (``Condition.judging_seed``)."""
    return condition.judging_seed()


@dataclass(frozen=True)
class JudgedCell:
    condition: Condition
    nothing: float  # doing nothing, judged
    best_known: float  # the best known program, judged
    best_known_source: str  # "tuned <family>" or "run <id>"
    best_on_judging: float  # the best of the same programs on the judging pairs themselves: the flattered bar
    shares: list[float]  # the experiment's runs, in replicate order
    share_errors: list[float]
    picked: int  # index in ``shares`` of the run the cell picks
    picking_fitness: float  # the fitness it was picked by (reported, or training)
    picked_judged: float  # its fitness on the judging pairs
    picked_reported: bool  # whether the picking fitness is a reported one (pairs the search did not fit)
    trials: list[int | None]  # trials simulated by each run (None: stored before they were counted)
    # commands those trials executed, by the model's count: a cost no machine changes (None: unknown)
    commands: list[int | None] = field(default_factory=list)

    @property
    def margin(self) -> float:
        return self.best_known - self.nothing

    @property
    def picked_share(self) -> float:
        return self.shares[self.picked]

    @property
    def picked_share_se(self) -> float:
        return self.share_errors[self.picked]

    @property
    def median_share(self) -> float:
        return float(np.median(self.shares))

    @property
    def median_share_se(self) -> float:
        """The standard error of the run (or the two runs) at the median."""
        order = np.argsort(self.shares, kind="stable")
        middle = order[(len(order) - 1) // 2 : len(order) // 2 + 1]
        return float(np.mean([self.share_errors[i] for i in middle]))

    @property
    def optimism(self) -> float:
        """Picking fitness − judged fitness of the picked run: how much the pick flattered it."""
        return self.picking_fitness - self.picked_judged

    @property
    def mean_trials(self) -> float | None:
        return _mean_if_known(self.trials)

    @property
    def mean_commands(self) -> float | None:
        """The executed commands of a run, on average: a cost to compare across machines."""
        return _mean_if_known(self.commands)

    def row(self) -> dict[str, Any]:
        return {
            "cell": self.condition.label(), "runs": len(self.shares), "nothing": round(self.nothing, 1),
            "best_known": round(self.best_known, 1), "best_known_source": self.best_known_source,
            "best_on_judging": round(self.best_on_judging, 1),
            "picked_share": round(self.picked_share, 3), "picked_share_se": round(self.picked_share_se, 3),
            "median_share": round(self.median_share, 3), "median_share_se": round(self.median_share_se, 3),
            "picked_by": "reported" if self.picked_reported else "training",
            "optimism": round(self.optimism, 1),
            "mean_trials": None if self.mean_trials is None else round(self.mean_trials),
            "mean_commands": None if self.mean_commands is None else round(self.mean_commands),
            "shares": [round(s, 3) for s in self.shares],
        }


def _mean_if_known(counts: list[int | None]) -> float | None:
    """The mean of per-run counts, or None unless every run has one."""
    known = [c for c in counts if c is not None]
    return float(np.mean(known)) if known and len(known) == len(counts) else None




def _same_cell(definition: dict[str, Any], condition: Condition, sim: dict[str, Any]) -> bool:
    return (definition["condition"]["noise"] == condition.noise
            and tuple(definition["condition"]["distance"]) == condition.distance and definition["sim"] == sim)


def judge_cells(store: Store, experiment_id: int, experiment: Experiment,
                pairs: int = JUDGING_PAIRS) -> list[JudgedCell]:
    """Per cell of the experiment with yardsticks and at least one finished run: its runs judged
    against the best program known for the cell in the whole store."""
    from ..yardsticks import CellYardsticks, score

    sim = to_dict(experiment.sim)
    every_run = [r for r in store.runs() if r.finished]
    tuned: dict[tuple, list] = {}  # (noise, distance) -> every tuned baseline of that condition stored
    for other in store.experiments():
        if other["definition"].get("sim") != sim:
            continue
        for data in store.yardsticks(other["id"]).values():
            y = CellYardsticks.from_dict(data)
            tuned.setdefault((y.noise, tuple(y.distance)), []).extend(y.baselines)
    runs = store.finished_runs(experiment_id)
    out = []
    for cell in experiment.cells():
        condition = cell.condition
        baselines = tuned.get((condition.noise, condition.distance), [])
        records = runs.get(cell.index, [])
        if not baselines or not records:
            continue
        others = [r for r in every_run if _same_cell(r.definition, condition, sim)]
        candidates = ([f"tuned {b.family}" for b in baselines] + [f"run {r.id}" for r in others])
        programs = ([b.program for b in baselines] + [r.best_program for r in others]
                    + [r.best_program for r in records])
        judged = score(programs, condition.judging_trials(pairs, experiment.sim), experiment.sim)
        fitness = judged.per_trial
        known = fitness[: len(candidates)].mean(axis=1)
        chosen = score(programs[: len(candidates)], condition.choosing_trials(pairs, experiment.sim), experiment.sim)
        best = int(np.argmax(chosen.fitness))
        evolved, nothing = fitness[len(candidates) :], float(judged.nothing_per_trial.mean())
        margin = float(known[best]) - nothing
        means = evolved.mean(axis=1)
        if margin > 0:
            shares = [float(s) for s in (means - nothing) / margin]
            errors = [float(np.std(e - fitness[best], ddof=1) / np.sqrt(pairs) / margin) for e in evolved]
        else:  # nothing to gain: not worse than standing still is everything (as studies.margin)
            shares = [1.0 if m >= nothing else 0.0 for m in means]
            errors = [0.0] * len(records)
        picked_record = pick_best_run(records)
        picked = records.index(picked_record)
        out.append(JudgedCell(
            condition=condition, nothing=nothing, best_known=float(known[best]), best_known_source=candidates[best],
            best_on_judging=float(known.max()),
            shares=shares, share_errors=errors, picked=picked, picking_fitness=picked_record.picking_fitness,
            picked_judged=float(means[picked]), picked_reported=picked_record.reported_fitness is not None,
            trials=[r.trials for r in records], commands=[r.commands for r in records],
        ))
    return out


def judged_verdict(cells: list[JudgedCell], picked_target: float = PICKED_TARGET,
                   median_target: float = MEDIAN_TARGET, picked_floor: float = PICKED_FLOOR) -> dict[str, Any]:
    """How many cells meet each part of the judged criterion, and how honest the picking fitness is."""
    if not cells:
        return {"cells": 0}
    optimism = np.array([c.optimism for c in cells])
    optimism_se = float(np.std(optimism, ddof=1) / np.sqrt(len(optimism))) if len(optimism) > 1 else None
    trials = [c.mean_trials for c in cells]
    commands = [c.mean_commands for c in cells]
    return {
        "cells": len(cells),
        "picked_run_reaches": sum(c.picked_share >= picked_target for c in cells),
        "median_run_reaches": sum(c.median_share >= median_target for c in cells),
        "picked_below_floor": sum(c.picked_share < picked_floor for c in cells),
        "picked_target": picked_target, "median_target": median_target, "picked_floor": picked_floor,
        "mean_picked_share": round(float(np.mean([c.picked_share for c in cells])), 3),
        "mean_median_share": round(float(np.mean([c.median_share for c in cells])), 3),
        # Picking fitness − judged fitness over the picked runs: honest when within 2 SE of 0.
        "mean_optimism": round(float(optimism.mean()), 2),
        "optimism_se": None if optimism_se is None else round(optimism_se, 2),
        "optimism_within_two_se": None if optimism_se is None else bool(abs(optimism.mean()) <= 2 * optimism_se),
        "mean_trials_per_run": None if None in trials else round(float(np.mean(trials))),
        "mean_commands_per_run": None if None in commands else round(float(np.mean(commands))),
        # What choosing the best known on the judging pairs themselves would have added to the bar.
        "mean_bar_flattery": round(float(np.mean([c.best_on_judging - c.best_known for c in cells])), 2),
    }
