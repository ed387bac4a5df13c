"""A Bayes policy for the one-dimensional reduction, and bounds on how far it is from optimal.

The reduction: the robot turns to the goal (SETCOURSEGOAL) and then only reads
(``MONITOR EVA 3``), moves along the line and stops. Its belief over the remaining distance r
starts from the prior — uniform over the condition's range — and is updated *exactly* by Bayes'
rule with the sensor's likelihood, Normal(r, w·r) clamped at 0, after every reading; k steps shift
it by k·step; a robot that touches the obstacle knows it (EVA 1) and stops. The belief is held on a
grid of cell width ``resolution`` (0.02 by default, a fifth of a step).

Deciding. After each reading the policy chooses k ≥ 0 steps and then STOP or read again:

* "move k, then stop": exact on the grid belief, for every k;
* "move k, then read": the move (its hit risk and energy) is exact on the grid; the reading is
  integrated over its predictive distribution (density-weighted nodes), each node's posterior is
  computed exactly on the grid, and the value of going on from that posterior is read from a
  table V(μ, σ): the value of a Gaussian belief N(μ, σ²) with any number of further readings,
  computed once per condition by dynamic programming (value iteration) over a discretised
  (μ, σ) belief space.

Error. :func:`bounds` states how good the policy is at the prior: its expected fitness (a lower
bound on the optimum, estimated on simulated trials) and an upper bound from an information
relaxation — the same problem except that the *second* reading gives the exact distance —
computed exactly on the grid over every k. The Bayes-optimal value lies between them. With w = 0
the first reading is exact, the relaxation is the problem itself and the gap is the simulation
error alone.

This module holds the problem, the policy and the bounds; their compiled numerics (grid pieces,
the Gaussian value table, decisions, the relaxation) are in :mod:`.bayes_kernel`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..sim import (
    DEFAULT_PARAMS,
    MONITOR,
    MOVE,
    SETCOURSEGOAL,
    STOP,
    Observation,
    SimParams,
    Trials,
    closeness,
    run_policy,
)
from . import bayes_kernel


@dataclass(frozen=True)
class Model:
    """The one-dimensional problem: sensor noise, step, costs and rewards."""

    noise: float
    step: float
    move_cost: float
    monitor_cost: float
    closeness: float
    scale: float
    hit_penalty: float

    @classmethod
    def of(cls, noise: float, params: SimParams = DEFAULT_PARAMS) -> Model:
        return cls(float(noise), params.step_length, params.move_cost, params.monitor_cost,
                   params.closeness_reward, params.closeness_scale, params.hit_penalty)

    def vector(self) -> np.ndarray:
        return np.array([self.noise, self.step, self.move_cost, self.monitor_cost, self.closeness, self.scale,
                         self.hit_penalty])


# ----------------------------------------------------------------------------- the policy


class BayesPolicy:
    """The 1-D Bayes policy for one condition, as a policy hook (see the module docstring)."""

    def __init__(self, noise: float, distance: tuple[float, float], params: SimParams = DEFAULT_PARAMS,
                 resolution: float = 0.02, nodes: int = 24):
        self.model = Model.of(noise, params)
        self.m = self.model.vector()
        self.noise = float(noise)
        self.nodes = nodes
        self.cells_per_step = int(round(params.step_length / resolution))
        if abs(self.cells_per_step * resolution - params.step_length) > 1e-9:
            raise ValueError("resolution must divide the step length")
        lo, hi = distance
        self.resolution = resolution
        size = int(math.ceil((hi + params.step_length) / resolution)) + 1
        self.grid = (np.arange(size) + 0.5) * resolution
        edges = np.arange(size + 1) * resolution
        overlap = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None)
        if overlap.sum() <= 0:  # a single start distance
            overlap = (np.abs(self.grid - lo) <= resolution / 2 + 1e-12).astype(float)
        self.prior = overlap / overlap.sum()
        # The Gaussian value table: μ up to the farthest start, σ from a hundredth of a step up to
        # the spread of the prior or of a first reading, whichever is larger.
        self.mu_step = 0.05
        n_mu = int(math.ceil((hi + 1.0) / self.mu_step)) + 1
        sd_max = max(1.0, 1.5 * (hi - lo) / math.sqrt(12.0), 1.5 * math.sqrt(max(self.noise, 1e-9) * hi))
        self.log_sd = np.linspace(math.log(0.001), math.log(sd_max), 48)
        if self.noise > 0:
            self.table = bayes_kernel.gauss_table(self.m, self.mu_step, n_mu, self.log_sd, 200, 1e-6)
        else:
            self.table = np.zeros((2, 2))  # unused: with w = 0 the first reading ends the uncertainty
        self._prior_key = self.prior.tobytes()
        self._first: tuple[int, bool, float] | None = None  # the decision on the prior, once made

    def candidates(self, belief: np.ndarray) -> np.ndarray:
        """Moves worth considering before a reading: to quantiles of the belief, and fractions of them."""
        cdf = np.cumsum(belief)
        out = {0}
        for p in (1e-6, 1e-5, 1e-4, 5e-4, 1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.25, 0.5):
            r = self.grid[min(len(self.grid) - 1, int(np.searchsorted(cdf, p)))]
            for fraction in (1.0, 0.85, 0.7, 0.5, 0.3):
                out.add(int(fraction * r / self.model.step))
        return np.array(sorted(out), dtype=np.int64)

    def decide(self, belief: np.ndarray) -> tuple[int, bool, float]:
        """(steps to move, read afterwards?, expected value of the rest of the trial).

        A decision is a function of the belief alone, and every trial begins with the prior: its
        first decision is made once (kept by the belief's bytes, so only an identical belief
        shares it)."""
        key = belief.tobytes()
        if key == self._prior_key:
            if self._first is None:
                self._first = self._decide(belief)
            return self._first
        return self._decide(belief)

    def _decide(self, belief: np.ndarray) -> tuple[int, bool, float]:
        k, read, value = bayes_kernel.decide(belief, self.grid, self.cells_per_step, self.m, self.candidates(belief),
                                             self.table, self.mu_step, self.log_sd, self.nodes)
        return int(k), bool(read), float(value)

    def update(self, belief: np.ndarray, reading: float) -> np.ndarray:
        """Exact Bayes update of the grid belief with one reading."""
        if self.noise == 0:
            post = np.zeros_like(belief)
            post[min(len(belief) - 1, int(reading / self.resolution))] = 1.0
            return post
        like = bayes_kernel.likelihoods(reading, self.grid, self.noise)
        post = belief * like
        total = post.sum()
        return post / total if total > 0 else belief

    def shift(self, belief: np.ndarray, steps: int) -> np.ndarray:
        shifted, _ = bayes_kernel.shift_alive(belief, min(len(belief), steps * self.cells_per_step))
        return shifted

    # -- the hook -------------------------------------------------------------

    def start(self, goal_direction: int) -> None:
        self.belief = self.prior.copy()
        self.known: float | None = None  # w = 0: the distance, once read
        self.queue: list[str] = [SETCOURSEGOAL]
        self.stop_after_queue = False
        self.awaiting_reading = False

    def act(self, observation: Observation) -> str:
        if observation.contact:  # touching: nothing can improve on stopping
            return STOP
        if self.awaiting_reading:
            self.awaiting_reading = False
            if self.noise == 0:
                self.known = observation.reading
            else:
                self.belief = self.update(self.belief, observation.reading)
        if self.queue:
            action = self.queue.pop(0)
            if action == MOVE:
                if self.known is not None:
                    self.known -= self.model.step
                else:
                    self.belief = self.shift(self.belief, 1)
            elif action == MONITOR:
                self.awaiting_reading = True
            return action
        if self.stop_after_queue:
            return STOP
        if self.known is not None:
            self.queue = [MOVE] * _best_known_moves(self.known, self.model)
            self.stop_after_queue = True
        else:
            k, read, _ = self.decide(self.belief)
            self.queue = [MOVE] * k + ([MONITOR] if read else [])
            self.stop_after_queue = not read
        return self.act(observation)


def _best_known_moves(distance: float, model: Model) -> int:
    """The MOVEs that maximise the fitness rule (sim.trial_fitness) once the distance is known
    exactly, never reaching the goal (that would be contact). The base reward, common to every
    choice, is left out of the comparison."""
    best_n, best = 0, model.closeness * closeness(distance, model.scale)
    n = 1
    while distance - n * model.step > 1e-9:
        value = model.closeness * closeness(distance - n * model.step, model.scale) - model.move_cost * n
        if value > best:
            best_n, best = n, value
        n += 1
    return best_n


# ----------------------------------------------------------------------------- results and bounds


@dataclass(frozen=True)
class BayesResult:
    test_fitness: float  # mean over the trials
    trial_fitness: list[float]
    readings: float


def run_bayes(trials: Trials, distance: tuple[float, float], params: SimParams = DEFAULT_PARAMS,
              policy: BayesPolicy | None = None) -> BayesResult:
    policy = policy or BayesPolicy(trials.noise, distance, params)
    traced = run_policy(policy, trials, params, record=False)
    fitness = [t.measures["fitness"] for t in traced]
    return BayesResult(float(np.mean(fitness)), fitness, float(np.mean([t.measures["readings"] for t in traced])))


@dataclass(frozen=True)
class Bounds:
    """Where the Bayes-optimal expected fitness of the 1-D reduction lies."""

    policy_value: float  # the policy's mean fitness on ``samples`` simulated trials (≤ optimum)
    policy_standard_error: float
    upper_bound: float  # the information relaxation (≥ optimum), discretisation allowance included
    samples: int
    discretisation: float = 0.0  # the allowance for the grid's half-cell error, within upper_bound

    @property
    def gap(self) -> float:
        """How far below the Bayes-optimal value the policy can be (simulation error aside)."""
        return max(0.0, self.upper_bound - self.policy_value)


def bounds(distance: tuple[float, float], simulated: Trials, params: SimParams = DEFAULT_PARAMS,
           policy: BayesPolicy | None = None, nodes: int = 48) -> Bounds:
    """The policy on ``simulated`` trials (drawn from the condition) and the relaxation bound."""
    policy = policy or BayesPolicy(simulated.noise, distance, params)
    result = run_bayes(simulated, distance, params, policy)
    upper = bayes_kernel.relaxed_value(policy.prior, policy.grid, policy.cells_per_step, policy.m, nodes)
    # Both pay SETCOURSEGOAL first; the relaxation's values are relative to the base reward. The
    # grid puts each distance at its cell's centre, at most half a cell from the true one, which
    # can change the closeness reward by at most this much: added so the bound covers it.
    discretisation = params.closeness_reward * (1.0 - math.exp(-policy.resolution / (2 * params.closeness_scale)))
    base = params.base_reward - params.setcourse_cost + discretisation
    fitness = np.array(result.trial_fitness)
    return Bounds(result.test_fitness, float(fitness.std(ddof=1) / math.sqrt(len(fitness))), base + upper,
                  len(fitness), discretisation)
