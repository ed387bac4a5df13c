"""Yardsticks of every cell of an experiment, computed on any executor and kept in the store.

A cell's yardsticks depend on its condition and model only, not on the experiment's runs: the
baselines are tuned on 150 training pairs drawn for the cell from the experiment's seed (the best
family chosen on as many other pairs of that seed), and every yardstick is scored on the cell's
test pairs — the pairs its evolved programs are retested on. So they are computed once per (condition, model, pairs) and kept in the store's cache
(``optima``), shared by every experiment with the same seed, test pairs and model (``paper`` and
``quick`` share their cells); each experiment also records its own copy for its report.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from ..config import to_dict
from ..experiment import Cell, Experiment, SideTask, Store
from ..sim import Condition
from . import CHOICE_STREAM, SIMULATION_STREAM, CellYardsticks, cell_yardsticks
from .optimum import BASELINES_VERSION, definition_params

#: Training pairs the baselines are tuned on, and simulated pairs the Bayes policy's bound uses.
TRAINING_PAIRS = 150
SIMULATED_PAIRS = 200
_TRAIN_DOMAIN = 13


def yardstick_definition(experiment: Experiment, cell: Cell, train_pairs: int = TRAINING_PAIRS,
                         simulated_pairs: int = SIMULATED_PAIRS) -> dict[str, Any]:
    """Everything a cell's yardsticks depend on: its condition, the model and the pairs."""
    w, (lo, hi) = cell.condition.noise, cell.condition.distance
    entropy = [experiment.seed, _TRAIN_DOMAIN, *(int(round(v * 1_000_000)) for v in (w, lo, hi))]
    return {
        "yardstick": "cell",
        "condition": cell.condition.as_dict(),
        "sim": to_dict(experiment.sim),
        "train_seed": int(np.random.SeedSequence(entropy).generate_state(1)[0]),
        "train_pairs": train_pairs,
        "test_seed": experiment.test_seed(cell),
        "test_pairs": experiment.ga.test_pairs,
        "simulated_pairs": simulated_pairs,
        "baselines_version": BASELINES_VERSION,
        # The yardsticks of an experiment are what its genomes can express.
        "max_commands": experiment.ga.genome_length,
    }


def yardstick_task(definition: dict[str, Any]) -> dict:
    """Pure work unit: the yardsticks of one cell, as plain data."""
    condition, sim = definition_params(definition)
    train = condition.trials(definition["train_seed"], definition["train_pairs"], sim)
    test = condition.test_trials(definition["test_seed"], definition["test_pairs"], sim)
    simulated = condition.trials(definition["test_seed"], definition["simulated_pairs"], sim, stream=SIMULATION_STREAM)
    choosing = condition.trials(definition["train_seed"], definition["train_pairs"], sim, stream=CHOICE_STREAM)
    return cell_yardsticks(condition, train, test, sim, simulated, threads=1,
                           max_commands=definition.get("max_commands"), choosing=choosing).as_dict()


def missing_definitions(store: Store, experiment_id: int, experiment: Experiment,
             on_cell: Callable[[int, CellYardsticks], None] | None,
             pairs: tuple[int, int] = (TRAINING_PAIRS, SIMULATED_PAIRS)) -> tuple[dict[int, CellYardsticks], dict]:
    """The cells' stored yardsticks (copying those the cache holds into the experiment) and the
    definitions of the cells still to compute, by cell index: those with none stored and those
    whose stored baselines were tuned on an earlier version of the grids (they stay in the store,
    read as they are, until the new ones replace them). ``pairs``: the training and simulated
    pairs of each cell (fewer for a quick atlas)."""
    stored = {cell: CellYardsticks.from_dict(data) for cell, data in store.yardsticks(experiment_id).items()}
    done = {cell: y for cell, y in stored.items() if y.baselines_version == BASELINES_VERSION}
    definitions = {}
    for cell in experiment.cells():
        if cell.index in done:
            continue
        definition = yardstick_definition(experiment, cell, *pairs)
        cached = store.optimum(definition)
        if cached is not None:
            store.save_yardsticks(experiment_id, cell.index, cached)
            done[cell.index] = CellYardsticks.from_dict(cached)
            if on_cell is not None:
                on_cell(cell.index, done[cell.index])
        else:
            definitions[cell.index] = (cell, definition)
    return done, definitions


def pending(store: Store, experiment_id: int, experiment: Experiment,
            pairs: tuple[int, int] = (TRAINING_PAIRS, SIMULATED_PAIRS)) -> bool:
    """Whether some cell's yardsticks are neither stored for the experiment nor in the cache."""
    return bool(missing_definitions(store, experiment_id, experiment, None, pairs)[1])


def _save(store: Store, experiment_id: int, index: int, definition: dict[str, Any], data: dict) -> CellYardsticks:
    store.save_optimum(definition, data)
    store.save_yardsticks(experiment_id, index, data)
    return CellYardsticks.from_dict(data)


def compute(store: Store, experiment_id: int, experiment: Experiment, executor,
            on_cell: Callable[[int, CellYardsticks], None] | None = None) -> dict[int, CellYardsticks]:
    """Yardsticks of every cell not yet stored for this experiment; returns all of them.

    A cell already computed for the same condition, model and pairs (by any experiment) is taken
    from the cache; the others run in parallel on ``executor``, the longest paths first.
    """
    done, definitions = missing_definitions(store, experiment_id, experiment, on_cell)
    futures = {executor.submit(yardstick_task, definition): index
               for index, (cell, definition) in sorted(definitions.items(),
                                                       key=lambda item: -item[1][0].condition.distance[1])}
    while futures:
        for future in executor.wait_first(list(futures)):
            index = futures.pop(future)
            done[index] = _save(store, experiment_id, index, definitions[index][1], future.result())
            if on_cell is not None:
                on_cell(index, done[index])
    return done


def warm_up() -> None:
    """Compile (or load from numba's cache) the Bayes policy's code on a tiny condition
    (experiment.runner.warm_up: one worker compiles it while another compiles the evaluator)."""
    from ..sim import DEFAULT_PARAMS
    from .bayes import BayesPolicy, bounds

    condition = Condition(0.5, (0.3, 0.5))
    trials = condition.trials(0, 2, DEFAULT_PARAMS, stream=SIMULATION_STREAM)
    bounds(condition.distance, trials, DEFAULT_PARAMS, BayesPolicy(0.5, condition.distance, DEFAULT_PARAMS), nodes=4)


def side_tasks(store: Store, experiment: Experiment,
               pairs: tuple[int, int] = (TRAINING_PAIRS, SIMULATED_PAIRS)) -> Callable[[int], list[SideTask]]:
    """For run_experiment: the yardsticks still missing, as work beside the runs (``reproduce``
    computes them while the grid runs, so no worker idles at its end), after a warm-up of their
    compiled code."""

    def tasks(experiment_id: int) -> list[SideTask]:
        _, definitions = missing_definitions(store, experiment_id, experiment, None, pairs)
        work = [SideTask(yardstick_task, (definition,), partial(_save, store, experiment_id, index, definition),
                         cell.condition.distance[1])
                for index, (cell, definition) in sorted(definitions.items())]
        return [SideTask(warm_up, (), _ignore, float("inf"))] + work if work else []

    return tasks


def _ignore(_result: Any) -> None:
    pass
