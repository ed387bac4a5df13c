"""A tiny atlas for tests: 2 noise levels × 2 distance ranges × 2 monitoring costs, a 1-point
evolution subgrid with a small GA, few pairs (seconds, not minutes)."""

from __future__ import annotations

from dataclasses import replace

from monitorgp.atlas import QUICK, AtlasDesign


def tiny_design(transfer_experiment: str = "quick") -> AtlasDesign:
    return replace(QUICK, noise_levels=(0.0, 3.0), distance_ranges=((1.0, 4.0), (4.0, 14.0)), monitor_costs=(2.0, 20.0),
                   evolution_noise=(1,), evolution_distances=(1,), evolution_seeds=1,
                   ga=replace(QUICK.ga, population=40, max_generations=8, test_pairs=10, training_pairs=20),
                   train_pairs=12, simulated_pairs=10, transfer_experiment=transfer_experiment)
