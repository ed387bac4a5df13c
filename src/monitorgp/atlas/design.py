"""What an atlas is made of: a dense grid of conditions for the optimum, a coarser one for evolution.

An atlas is stored as ordinary experiments of the results store, so it resumes like any
experiment (finished work is never redone) and its yardsticks share the store's cache:

* ``{name}/phase c={cost}``, one per monitoring cost: noise levels × distance ranges with no
  runs; each cell's yardsticks (the tuned baselines, the Bayes policy) are the optimum there;
* ``{name}/evolution``: a coarser subgrid at the model's monitoring cost, a few seeds per cell,
  with the default GA. Its cells are cells of the phase grid, so their yardsticks are shared.

Experiments whose name starts with an atlas prefix are the atlas's own: the study commands
(``report``, ``yardsticks``…) do not pick them as "the" experiment of a store.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..evolve import DEFAULT_GA, PAPER_LITERAL, GAParams
from ..experiment import Experiment, experiment_from_definition, load_preset
from ..sim import DEFAULT_PARAMS, SimParams

#: Every atlas experiment's name starts with one of these, then "/".
ATLAS_NAMES = ("atlas", "atlas-quick")


def is_atlas_experiment(name: str) -> bool:
    return any(name.startswith(prefix + "/") for prefix in ATLAS_NAMES)


def narrow_ranges(low: float, high: float, count: int) -> tuple[tuple[float, float], ...]:
    """``count`` adjacent distance ranges of equal width covering [low, high]."""
    edges = np.round(np.linspace(low, high, count + 1), 6)
    return tuple((float(a), float(b)) for a, b in zip(edges[:-1], edges[1:], strict=True))


@dataclass(frozen=True)
class AtlasDesign:
    name: str
    noise_levels: tuple[float, ...]
    distance_ranges: tuple[tuple[float, float], ...]
    monitor_costs: tuple[float, ...]
    # The evolution subgrid: indices into noise_levels and distance_ranges.
    evolution_noise: tuple[int, ...]
    evolution_distances: tuple[int, ...]
    evolution_seeds: int
    ga: GAParams = DEFAULT_GA  # the evolution subgrid: the default GA, as the paper preset
    sim: SimParams = DEFAULT_PARAMS  # the model; its monitor_cost is the evolution subgrid's
    seed: int = 1993
    # Pairs the yardsticks of a point are tuned on and (simulated) bounded with; fewer for --quick.
    train_pairs: int = 150
    simulated_pairs: int = 200
    # The experiment whose cells' winners the transfer matrix scores everywhere.
    transfer_experiment: str = "paper"

    def __post_init__(self) -> None:
        if self.sim.monitor_cost not in self.monitor_costs:
            raise ValueError(f"the model's monitoring cost {self.sim.monitor_cost:g} must be one of the atlas's costs")
        for name, indices, size in (("evolution_noise", self.evolution_noise, len(self.noise_levels)),
                                    ("evolution_distances", self.evolution_distances, len(self.distance_ranges))):
            if not all(0 <= i < size for i in indices):
                raise ValueError(f"{name}: indices must lie in 0..{size - 1}")

    def phase(self, cost: float) -> Experiment:
        """The phase grid at one monitoring cost (no runs: its yardsticks are what is computed).

        Of its GA only the genome length (the yardsticks are what a genome can express) and the
        test pairs matter; the rest is fixed to the paper's settings, so that a new default GA
        does not make a stored atlas's phase grids look like different experiments."""
        ga = replace(PAPER_LITERAL, genome_length=self.ga.genome_length, test_pairs=self.ga.test_pairs)
        return Experiment(
            name=f"{self.name}/phase c={cost:g}", noise_levels=self.noise_levels,
            distance_ranges=self.distance_ranges, seeds_per_cell=0, seed=self.seed, ga=ga,
            sim=replace(self.sim, monitor_cost=cost),
            description=f"atlas {self.name}: the optimum at monitoring cost {cost:g}")

    def phases(self) -> list[Experiment]:
        return [self.phase(cost) for cost in self.monitor_costs]

    def evolution(self) -> Experiment:
        return Experiment(
            name=f"{self.name}/evolution", noise_levels=tuple(self.noise_levels[i] for i in self.evolution_noise),
            distance_ranges=tuple(self.distance_ranges[i] for i in self.evolution_distances),
            seeds_per_cell=self.evolution_seeds, seed=self.seed, ga=self.ga, sim=self.sim,
            description=f"atlas {self.name}: evolution on a subgrid at monitoring cost {self.sim.monitor_cost:g}")

    def points(self) -> int:
        return len(self.noise_levels) * len(self.distance_ranges) * len(self.monitor_costs)


#: The full atlas: 13 noise levels from 0 to 5, finer at low noise (a first atlas in steps of 0.5
#: put the whole change of strategy between w = 0 and 0.5) and holding the paper's 0, 0.2, 1, 3, 5;
#: ten ranges of width 1.9 from 1 to 20; monitoring costs 2, 10, 20; evolution on 5 × 5 of those
#: points (the paper's noise levels) at the model's cost, 3 seeds each.
FULL = AtlasDesign(
    name="atlas",
    noise_levels=(0.0, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0),
    distance_ranges=narrow_ranges(1.0, 20.0, 10),
    monitor_costs=(2.0, 10.0, 20.0),
    evolution_noise=(0, 2, 6, 10, 12),
    evolution_distances=(0, 2, 4, 7, 9),
    evolution_seeds=3,
)

#: A small atlas for trying the command (under two minutes on two cores): 3 × 3 points per cost,
#: yardsticks on fewer pairs, evolution on 2 × 2 points with the quick preset's GA, 1 seed.
QUICK = AtlasDesign(
    name="atlas-quick",
    noise_levels=(0.0, 0.5, 3.0),
    distance_ranges=narrow_ranges(1.0, 16.0, 3),
    monitor_costs=(2.0, 10.0, 20.0),
    evolution_noise=(0, 2),
    evolution_distances=(0, 2),
    evolution_seeds=1,
    ga=load_preset("quick").ga,  # the quick preset's GA: a smaller population, fewer generations
    train_pairs=25,
    simulated_pairs=30,
    transfer_experiment="quick",
)

DESIGNS = {"full": FULL, "quick": QUICK}
TRANSFER_EXPERIMENTS = {design.name: design.transfer_experiment for design in DESIGNS.values()}


def design_from_experiments(name: str, experiments: list[dict[str, Any]]) -> AtlasDesign | None:
    """The atlas ``name`` as a store recorded it (its phase and evolution experiments), or None.

    Reading an atlas needs what was computed, not today's preset: a store written by an older or
    a smaller design is read by its own grid."""
    phases = [experiment_from_definition(e["definition"]) for e in experiments
              if e["name"].startswith(f"{name}/phase c=")]
    evolution = next((experiment_from_definition(e["definition"]) for e in experiments
                      if e["name"] == f"{name}/evolution"), None)
    if not phases or evolution is None:
        return None
    first = phases[0]
    try:
        return AtlasDesign(
            name=name, noise_levels=first.noise_levels, distance_ranges=first.distance_ranges,
            monitor_costs=tuple(sorted(p.sim.monitor_cost for p in phases)),
            evolution_noise=tuple(first.noise_levels.index(w) for w in evolution.noise_levels),
            evolution_distances=tuple(first.distance_ranges.index(d) for d in evolution.distance_ranges),
            evolution_seeds=evolution.seeds_per_cell, ga=evolution.ga, sim=evolution.sim, seed=evolution.seed,
            transfer_experiment=TRANSFER_EXPERIMENTS.get(name, "paper"))
    except ValueError:  # a subgrid off the phase grid: not an atlas this code wrote
        return None
