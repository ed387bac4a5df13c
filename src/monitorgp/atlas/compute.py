"""Computing an atlas into a results store, on any executor, resumably.

Everything is work units the experiment runner already knows how to schedule: the evolution
subgrid's runs (checkpointed, resumed after a kill), and beside them, as side tasks, the
yardsticks of every phase point (each saved as it finishes, in the store's cache) and the
transfer matrix (one task, cached under everything it depends on). A killed atlas redoes at most
the work that was in flight; its results do not depend on the number of workers, because each
unit is a pure function of its definition.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..experiment import (
    Experiment,
    Progress,
    SideTask,
    Store,
    definition_key,
    experiment_from_definition,
    pick_best_run,
    run_experiment,
    stored_experiment,
)
from ..language import parse_program
from ..yardsticks import CellYardsticks, score
from ..yardsticks import study as yardstick_study
from .design import AtlasDesign

TRANSFER_VERSION = 1


@dataclass
class AtlasProgress:
    """Work units done / total (runs, phase points and the transfer task together)."""

    total: int
    done: int = 0


def register(store: Store, experiment: Experiment) -> int:
    """The atlas experiment's id. An atlas grid stored with another definition (a store written by
    an earlier version of the atlas) is regrouped under the new one: its runs and the cached
    yardsticks stay in the store and are reused wherever the new grid has the same points."""
    for entry in store.experiments():
        if entry["name"] == experiment.name and entry["definition"] != json.loads(json.dumps(experiment.definition())):
            store.regroup_experiment(experiment.name)
    return store.register_experiment(experiment.definition(), experiment.description,
                                     [(cell.index, replicate, spec.definition()) for cell, replicate, spec in experiment.runs()])


def find_experiment(store: Store, name: str) -> tuple[int, Experiment] | None:
    for entry in store.experiments():
        if entry["name"] == name:
            return entry["id"], stored_experiment(store, entry)
    return None


# ----------------------------------------------------------------------------- transfer

def transfer_sources(store: Store, experiment_id: int, experiment: Experiment) -> dict[str, Any] | None:
    """What the transfer matrix scores, if the experiment is finished and has its yardsticks:
    per cell its evolved winner (best by training fitness) and its best tuned program."""
    yardsticks = store.yardsticks(experiment_id)
    cells = experiment.cells()
    if len(yardsticks) < len(cells):
        return None
    winners: dict[int, Any] = {}
    for index, _replicate, record in store.experiment_runs(experiment_id):
        if not record.finished:
            return None
        winners[index] = record if index not in winners else pick_best_run([winners[index], record])
    if len(winners) < len(cells):
        return None
    tuned = {i: CellYardsticks.from_dict(yardsticks[i]).best_baseline for i in range(len(cells))}
    return {
        "transfer": "cells", "version": TRANSFER_VERSION,
        "experiment": experiment.definition(),
        "evolved": [winners[c.index].best_program for c in cells],
        "tuned": [tuned[c.index].program for c in cells],
        "tuned_families": [tuned[c.index].family for c in cells],
    }


def transfer_task(definition: dict[str, Any]) -> dict[str, Any]:
    """Pure work unit: every program of ``definition`` scored on every cell's test pairs."""
    experiment = experiment_from_definition(definition["experiment"])
    programs = [parse_program(text, f"transfer program {i}", experiment.sim.language)
                for i, text in enumerate(definition["evolved"] + definition["tuned"])]
    fitness = []
    for cell in experiment.cells():
        trials = cell.condition.test_trials(experiment.test_seed(cell), experiment.ga.test_pairs, experiment.sim)
        fitness.append(score(programs, trials, experiment.sim, threads=1).fitness.tolist())
    matrix = np.array(fitness).T  # programs × target cells
    count = len(definition["evolved"])
    return {"evolved": matrix[:count].tolist(), "tuned": matrix[count:].tolist()}


# ----------------------------------------------------------------------------- the atlas

def pending_work(store: Store, design: AtlasDesign) -> tuple[dict[str, int], list[SideTask], int]:
    """Register the atlas's experiments; return their ids by name, the side tasks still to do
    (one per distinct yardstick definition, and the transfer task if it can be done), and the
    number of runs still to finish."""
    pairs = (design.train_pairs, design.simulated_pairs)
    ids: dict[str, int] = {}
    wanted: dict[str, tuple[dict[str, Any], list[tuple[int, int]], float]] = {}
    for experiment in [*design.phases(), design.evolution()]:
        experiment_id = ids[experiment.name] = register(store, experiment)
        _, missing = yardstick_study.missing_definitions(store, experiment_id, experiment, None, pairs)
        for index, (cell, definition) in missing.items():
            key = definition_key(definition)
            if key not in wanted:
                wanted[key] = (definition, [], cell.condition.distance[1])
            wanted[key][1].append((experiment_id, index))
    tasks = [SideTask(yardstick_study.yardstick_task, (definition,), _saver(store, definition, targets), distance)
             for definition, targets, distance in wanted.values()]
    source = find_experiment(store, design.transfer_experiment)
    if source is not None:
        definition = transfer_sources(store, *source)
        if definition is not None and store.optimum(definition) is None:
            tasks.append(SideTask(transfer_task, (definition,), _saver(store, definition, []), 0.0))
    runs_left = sum(not record.finished for _, _, record in store.experiment_runs(ids[design.evolution().name]))
    return ids, tasks, runs_left


def _saver(store: Store, definition: dict[str, Any], targets: list[tuple[int, int]]) -> Callable[[dict], None]:
    """Keep a result in the store's cache, and as the yardsticks of each (experiment, cell) target."""

    def save(data: dict) -> None:
        store.save_optimum(definition, data)
        for experiment_id, index in targets:
            store.save_yardsticks(experiment_id, index, data)

    return save


def run_atlas(store: Store, design: AtlasDesign, executor, checkpoint_every: int = 10,
              on_progress: Callable[[AtlasProgress], None] | None = None) -> dict[str, int]:
    """Compute (or finish) the atlas in ``store``; returns its experiments' ids by name."""
    ids, tasks, runs_left = pending_work(store, design)
    progress = AtlasProgress(total=len(tasks) + runs_left)
    side_done = 0

    def counted(task: SideTask) -> SideTask:
        def on_done(result: Any) -> None:
            nonlocal side_done
            task.on_done(result)
            side_done += 1

        return SideTask(task.fn, task.args, on_done, task.distance)

    def on_runs(runs: Progress) -> None:
        progress.done = side_done + runs.done - runs.done_at_start
        if on_progress is not None:
            on_progress(progress)

    work = [counted(task) for task in tasks]
    if any(task.fn is yardstick_study.yardstick_task for task in work):
        work.insert(0, SideTask(yardstick_study.warm_up, (), lambda _: None, float("inf")))
    run_experiment(store, design.evolution(), executor, checkpoint_every, on_runs, lambda _id: work)
    return ids
