"""The clairvoyant bound: the best fitness any program could reach on a trial.

Every MOVE changes the distance to the goal by at most one step, so ending at distance δ from a
start at distance d takes at least ⌈(d − δ)/step⌉ MOVEs, each costing ``move_cost``; touching the
obstacle costs the hit penalty, which outweighs the whole closeness reward. Hence for every
program, on every trial,

    fitness ≤ max over n ≥ 0 of  base + closeness·exp(−max(d − n·step, 0)/scale) − n·move_cost

(at n ≥ d/step the closeness term is its supremum 1: ending *at* the goal would be contact).
Turning and monitoring cost extra, so the bound is not always reached; a clairvoyant robot on the
line to the goal (:func:`clairvoyant_on_line`) comes within a turn and the last fraction of a step.
"""

from __future__ import annotations

import math

import numpy as np

from ..sim import DEFAULT_PARAMS, SimParams, Trials, trial_fitness


def clairvoyant_bound(distance: float, params: SimParams = DEFAULT_PARAMS) -> float:
    """The bound above for one start distance."""
    best = -math.inf
    for n in range(int(math.ceil(distance / params.step_length)) + 1):
        remaining = max(distance - n * params.step_length, 0.0)
        best = max(best, trial_fitness(remaining, n * params.move_cost, 0, params))
    return best


def clairvoyant_on_line(distance: float, facing: bool, params: SimParams = DEFAULT_PARAMS) -> float:
    """What a robot that knows the distance reaches on the line to the goal, never touching it."""
    turn = 0.0 if facing else params.setcourse_cost
    best = trial_fitness(distance, 0.0, 0, params)
    n = 1
    while distance - n * params.step_length > 1e-9:
        best = max(best, trial_fitness(distance - n * params.step_length, n * params.move_cost + turn, 0, params))
        n += 1
    return best


def trial_bounds(trials: Trials, params: SimParams = DEFAULT_PARAMS) -> np.ndarray:
    return np.array([clairvoyant_bound(float(d), params) for d in trials.pairs.start_distance])
