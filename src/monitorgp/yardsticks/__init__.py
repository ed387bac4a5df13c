"""Yardsticks: how good a strategy is in absolute terms, per condition.

For a condition (w, distance range): doing nothing; the best tuned baseline of each family
(:mod:`.baselines`); the Bayes policy of the one-dimensional reduction with bounds on its distance
from optimal (:mod:`.bayes`); and the clairvoyant bound no program can beat (:mod:`.clairvoyant`).
The optimum of a cell for a candidate model is :mod:`.optimum`'s tasks. :mod:`.judging` is the one
way programs are scored beside doing nothing on a condition's pairs (public: ``score``,
``nothing_fitness``, ``share``). :mod:`.study` (the
yardsticks of an experiment's cells, computed as side tasks and stored) is a public module,
imported on use: ``from monitorgp.yardsticks import study``.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..sim import DEFAULT_PARAMS, Condition, Pairs, SimParams, Trials
from .baselines import (
    BESIDE_FAMILIES,
    CHOICE_STREAM,
    FAMILIES,
    ONE_DIMENSIONAL_FAMILIES,
    TunedBaseline,
    tune,
    tune_all,
)
from .bayes import BayesPolicy, Bounds, bounds, run_bayes
from .clairvoyant import clairvoyant_bound, trial_bounds
from .judging import Scores, nothing_fitness, score, share
from .optimum import (
    BASELINES_VERSION,
    bayes_definition,
    bayes_task,
    optimum_definition,
    optimum_task,
)

#: Stream of the simulated trials on which the Bayes policy's expected value is estimated.
SIMULATION_STREAM = 2


@dataclass(frozen=True)
class CellYardsticks:
    noise: float
    distance: tuple[float, float]
    nothing: float  # test fitness of doing nothing
    baselines: list[TunedBaseline]
    bayes: float  # test fitness of the Bayes policy
    bayes_readings: float
    bounds: Bounds
    clairvoyant: float  # mean clairvoyant bound over the test pairs
    train_pairs: int
    test_pairs: int
    seconds: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)
    # Baselines limited to programs a genome of this many commands can express (None: any length).
    max_commands: int | None = None
    # The grids' version (optimum.BASELINES_VERSION) they were tuned on; None: stored before it was kept.
    baselines_version: int | None = None

    @property
    def best_baseline(self) -> TunedBaseline:
        """The family chosen on the choosing pairs (on training fitness where none were used),
        scored on test."""
        return max(self.baselines, key=lambda b: b.selection_fitness)

    def share(self, evolved: float) -> float | None:
        """The evolved program's share of the achievable improvement (Bayes − nothing)."""
        room = self.bayes - self.nothing
        return None if room <= 0 else (evolved - self.nothing) / room

    def as_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["distance"] = list(self.distance)
        data["bounds"] = asdict(self.bounds)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CellYardsticks:
        data = dict(data)
        data["distance"] = tuple(data["distance"])
        data["baselines"] = [TunedBaseline(**b) for b in data["baselines"]]
        data["bounds"] = Bounds(**data["bounds"])
        return cls(**data)


def concat(trials: list[Trials]) -> Trials:
    """Several sets of trials with the same noise level as one (each table drawn in full: the
    joined table has no one noise stream to draw more of)."""
    fields = ("start_x", "start_y", "goal_x", "goal_y", "heading", "goal_direction", "start_distance")
    pairs = Pairs(**{f: np.concatenate([getattr(t.pairs, f) for t in trials]) for f in fields})
    return Trials(pairs=pairs, noise=trials[0].noise, normals=np.concatenate([t.widened().normals for t in trials]))


def cell_yardsticks(
    condition: Condition,
    train: Trials,
    test: Trials,
    params: SimParams = DEFAULT_PARAMS,
    simulated: Trials | None = None,
    threads: int | None = None,
    max_commands: int | None = None,
    choosing: Trials | None = None,
) -> CellYardsticks:
    """Every yardstick of one condition; ``simulated`` trials estimate the Bayes policy's value;
    with ``max_commands`` the baselines are only programs that fit in a genome that long; the best
    family is chosen on ``choosing`` (the yardsticks of a cell draw as many as ``train`` from its
    seed's CHOICE_STREAM; None: by training fitness)."""
    started = time.perf_counter()
    nothing = nothing_fitness(test, params, threads)
    baselines = tune_all(train, test, params, condition.distance, threads, max_commands, choosing)
    policy = BayesPolicy(condition.noise, condition.distance, params)
    bayes = run_bayes(test, condition.distance, params, policy)
    if simulated is None:
        simulated = condition.trials(0, 200, params, stream=SIMULATION_STREAM)
    bound = bounds(condition.distance, simulated, params, policy)
    return CellYardsticks(
        noise=condition.noise, distance=condition.distance, nothing=nothing, baselines=baselines,
        bayes=bayes.test_fitness, bayes_readings=bayes.readings, bounds=bound,
        clairvoyant=float(trial_bounds(test, params).mean()), train_pairs=len(train), test_pairs=len(test),
        seconds=time.perf_counter() - started, max_commands=max_commands, baselines_version=BASELINES_VERSION,
    )


__all__ = ["BESIDE_FAMILIES", "CHOICE_STREAM", "FAMILIES", "ONE_DIMENSIONAL_FAMILIES", "SIMULATION_STREAM", "BayesPolicy", "Bounds",
           "CellYardsticks", "Scores", "TunedBaseline", "bayes_definition", "bayes_task", "cell_yardsticks", "clairvoyant_bound",
           "concat", "judging", "nothing_fitness", "optimum_definition", "optimum_task", "run_bayes", "score", "share",
           "study", "trial_bounds", "tune", "tune_all"]
