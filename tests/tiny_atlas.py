"""A tiny atlas for tests: 2 noise levels × 2 distance ranges × 2 monitoring costs, a 1-point
evolution subgrid with a small GA, few pairs (seconds, not minutes)."""

from __future__ import annotations

from dataclasses import replace

from monitorgp.atlas import QUICK, AtlasDesign, run_atlas
from monitorgp.experiment import Experiment, Store, make_executor, run_experiment
from monitorgp.yardsticks import study as yardstick_study

SOURCE = "tiny-source"  # the experiment whose winners the tiny atlas transfers


def tiny_design(transfer_experiment: str = "quick") -> AtlasDesign:
    return replace(QUICK, noise_levels=(0.0, 3.0), distance_ranges=((1.0, 4.0), (4.0, 9.0)), monitor_costs=(2.0, 20.0),
                   evolution_noise=(1,), evolution_distances=(1,), evolution_seeds=1,
                   ga=replace(QUICK.ga, population=40, max_generations=8, test_pairs=10, training_pairs=20),
                   train_pairs=12, simulated_pairs=10, transfer_experiment=transfer_experiment)


def source_experiment(design: AtlasDesign) -> Experiment:
    return Experiment(name=SOURCE, noise_levels=(0.0, 1.0), distance_ranges=((1.0, 4.0),), seeds_per_cell=2,
                      seed=7, ga=design.ga, sim=design.sim)


def build_atlas_store(db):
    """A store with a finished source experiment (and its yardsticks) and the tiny atlas; returns
    (db, design, the source's experiment id, the atlas's progress reports)."""
    design = tiny_design(SOURCE)
    source = source_experiment(design)
    executor = make_executor(1)
    with Store.open(db) as store:
        source_id = run_experiment(store, source, executor, side_tasks=yardstick_study.side_tasks(store, source))
        seen = []
        run_atlas(store, design, executor, on_progress=lambda p: seen.append((p.done, p.total)))
    return db, design, source_id, seen
