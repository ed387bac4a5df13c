"""Yardsticks of every cell of an experiment, computed on any executor and kept in the store.

A cell's baselines are tuned on the training pairs of all its runs together (seeds × 15 pairs:
a yardstick of what the cell's data allow, not of one run) and every yardstick is scored on the
cell's test pairs — the pairs its evolved programs are retested on.
"""

from __future__ import annotations

from collections.abc import Callable

from ..experiment import Experiment, Store
from ..sim import TEST_STREAM, Condition, SimParams
from . import SIMULATION_STREAM, CellYardsticks, cell_yardsticks, concat


def yardstick_task(condition: Condition, run_seeds: list[int], training_pairs: int, test_seed: int,
                   test_pairs: int, sim: SimParams, simulated_pairs: int = 200) -> dict:
    """Pure work unit: the yardsticks of one cell, as plain data."""
    train = concat([condition.trials(seed, training_pairs, sim) for seed in run_seeds])
    test = condition.trials(test_seed, test_pairs, sim, stream=TEST_STREAM)
    simulated = condition.trials(test_seed, simulated_pairs, sim, stream=SIMULATION_STREAM)
    return cell_yardsticks(condition, train, test, sim, simulated, threads=1).as_dict()


def compute(store: Store, experiment_id: int, experiment: Experiment, executor,
            on_cell: Callable[[int, CellYardsticks], None] | None = None) -> dict[int, CellYardsticks]:
    """Yardsticks of every cell not yet stored; returns all of them."""
    done = {cell: CellYardsticks.from_dict(data) for cell, data in store.yardsticks(experiment_id).items()}
    futures = {}
    for cell in experiment.cells():
        if cell.index in done:
            continue
        seeds = [experiment.run_seed(cell, r) for r in range(experiment.seeds_per_cell)]
        future = executor.submit(yardstick_task, cell.condition, seeds, experiment.ga.training_pairs,
                                 experiment.test_seed(cell), experiment.ga.test_pairs, experiment.sim)
        futures[future] = cell.index
    while futures:
        for future in executor.wait_first(list(futures)):
            cell = futures.pop(future)
            data = future.result()
            store.save_yardsticks(experiment_id, cell, data)
            done[cell] = CellYardsticks.from_dict(data)
            if on_cell is not None:
                on_cell(cell, done[cell])
    return done
