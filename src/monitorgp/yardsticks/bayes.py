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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..sim import DEFAULT_PARAMS, SimParams, Trials
from ..sim.policy import MONITOR, MOVE, SETCOURSEGOAL, STOP, Observation, run_policy

# Probabilists' Gauss–Hermite nodes and normalised weights (6 points).
_GH_X = np.array([-3.324257433552119, -1.889175877753711, -0.6167065901925942, 0.6167065901925942,
                  1.889175877753711, 3.324257433552119])
_GH_W = np.array([0.002555784402056249, 0.08861574604191454, 0.40882846955602925, 0.40882846955602925,
                  0.08861574604191454, 0.002555784402056249])
#: Safety margins (in standard deviations) of the candidate moves of the Gaussian DP.
_MARGINS = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 8.0, 11.0])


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


# ----------------------------------------------------------------------------- exact grid pieces
# m = (w, step, move_cost, monitor_cost, closeness, scale, hit_penalty)

@njit(cache=True)
def _phi(x):
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


@njit(cache=True)
def _likelihood(z, r, w):
    """p(reading z | distance r) for w > 0: Normal(r, w·r) density, or at z = 0 the clamped mass."""
    sd = math.sqrt(w * r)
    if z <= 0.0:
        return _phi(-r / sd)
    return math.exp(-0.5 * ((z - r) / sd) ** 2) / (sd * math.sqrt(2.0 * math.pi))


@njit(cache=True)
def _hit_value(i, cells_per_step, m):
    """Value of a trial whose distance lies in cell i when the robot walks into the obstacle."""
    return m[4] - m[6] - m[2] * (i // cells_per_step + 1)


@njit(cache=True)
def _stop_values(belief, grid, cells_per_step, m):
    """Expected value of "move k steps, then stop", for every k, exact on the grid belief."""
    step, move_cost, closeness, scale = m[1], m[2], m[4], m[5]
    g = grid.shape[0]
    e_suffix = np.zeros(g + 1)  # Σ_{i ≥ j} b_i·exp(-r_i/scale)
    p_suffix = np.zeros(g + 1)  # Σ_{i ≥ j} b_i
    for i in range(g - 1, -1, -1):
        e_suffix[i] = e_suffix[i + 1] + belief[i] * math.exp(-grid[i] / scale)
        p_suffix[i] = p_suffix[i + 1] + belief[i]
    hit_prefix = np.zeros(g + 1)
    for i in range(g):
        hit_prefix[i + 1] = hit_prefix[i] + belief[i] * _hit_value(i, cells_per_step, m)
    k_max = g // cells_per_step + 1
    out = np.empty(k_max + 1)
    for k in range(k_max + 1):
        first = min(g, k * cells_per_step)
        alive = closeness * e_suffix[first] * math.exp(k * step / scale) - move_cost * k * p_suffix[first]
        out[k] = alive + hit_prefix[first]
    return out


@njit(cache=True)
def _support(belief):
    lo, hi = 0, belief.shape[0]
    while lo < hi and belief[lo] <= 0.0:
        lo += 1
    while hi > lo and belief[hi - 1] <= 0.0:
        hi -= 1
    return lo, hi


@njit(cache=True)
def _reading_nodes(belief, grid, w, count):
    """Quadrature of the predictive reading: (z nodes, weights, posteriors), for w > 0.

    Node 0 is z = 0 with the clamped mass; the others are midpoints of ``count`` equal bins over
    the range readings can take, weighted by the exact predictive density. Row j of the
    posteriors is the exact grid posterior after reading z_j.
    """
    g = grid.shape[0]
    lo, hi = _support(belief)
    r_lo, r_hi = grid[lo], grid[hi - 1]
    z_lo = max(0.0, r_lo - 6.0 * math.sqrt(w * r_lo))
    z_hi = r_hi + 6.0 * math.sqrt(w * r_hi)
    width = (z_hi - z_lo) / count
    z = np.empty(count + 1)
    z[0] = 0.0
    for j in range(count):
        z[j + 1] = z_lo + (j + 0.5) * width
    weights = np.zeros(count + 1)
    posteriors = np.zeros((count + 1, g))
    for j in range(count + 1):
        total = 0.0
        for i in range(lo, hi):
            p = belief[i] * _likelihood(z[j], grid[i], w)
            posteriors[j, i] = p
            total += p
        if total > 0.0:
            posteriors[j, lo:hi] /= total
        weights[j] = total if j == 0 else total * width
    s = weights.sum()
    if s > 0.0:
        weights /= s
    return z, weights, posteriors


# ----------------------------------------------------------------------------- the Gaussian DP

@njit(cache=True)
def _gauss_stop_at(mu, sd, k, m):
    step, move_cost, closeness, scale, hit_penalty = m[1], m[2], m[4], m[5], m[6]
    s = k * step
    a = sd / scale
    alive = closeness * math.exp((s - mu) / scale + 0.5 * a * a) * _phi((mu - s) / sd - a)
    return alive + _phi((s - mu) / sd) * (closeness - hit_penalty) - move_cost * k


@njit(cache=True)
def _gauss_stop(mu, sd, m):
    """Best "move k, then stop" for N(mu, sd²): a coarse scan over k, then a fine one (unimodal)."""
    k_hi = int(max(0.0, (mu + sd) / m[1])) + 1
    stride = max(1, k_hi // 16)
    best_k, best = 0, _gauss_stop_at(mu, sd, 0, m)
    for k in range(stride, k_hi + 1, stride):
        value = _gauss_stop_at(mu, sd, k, m)
        if value > best:
            best_k, best = k, value
    for k in range(max(0, best_k - stride + 1), min(k_hi, best_k + stride - 1) + 1):
        value = _gauss_stop_at(mu, sd, k, m)
        if value > best:
            best = value
    return best


@njit(cache=True)
def _interp(table, mu_step, log_sd, mu, sd):
    """Bilinear interpolation of table[μ index, σ index] (σ on a log grid), clamped at the edges."""
    n_mu, n_sd = table.shape
    x = min(max(mu / mu_step, 0.0), n_mu - 1.000001)
    i = int(x)
    fx = x - i
    ls = math.log(max(sd, 1e-12))
    y = (ls - log_sd[0]) / (log_sd[1] - log_sd[0])
    y = min(max(y, 0.0), n_sd - 1.000001)
    j = int(y)
    fy = y - j
    return ((1 - fx) * ((1 - fy) * table[i, j] + fy * table[i, j + 1])
            + fx * ((1 - fy) * table[i + 1, j] + fy * table[i + 1, j + 1]))


@njit(cache=True)
def _gauss_backup(mu, sd, m, table, mu_step, log_sd):
    """Value of N(mu, sd²): stop after the best k, or move k, read, and continue (from ``table``)."""
    w, step, move_cost, monitor_cost, closeness, hit_penalty = m[0], m[1], m[2], m[3], m[4], m[6]
    best = _gauss_stop(mu, sd, m)
    last = -1
    for c in range(_MARGINS.shape[0]):
        k = int(max(0.0, (mu - _MARGINS[c] * sd) / step))
        if k == last:
            continue
        last = k
        mu_k = mu - k * step
        if mu_k <= 1e-9:
            continue
        p_hit = _phi((k * step - mu) / sd)
        noise_var = max(w * mu_k, 1e-12)
        post_var = 1.0 / (1.0 / (sd * sd) + 1.0 / noise_var)
        post_sd = math.sqrt(post_var)
        predictive_sd = math.sqrt(sd * sd + noise_var)
        expected = 0.0
        for q in range(_GH_X.shape[0]):
            z = mu_k + predictive_sd * _GH_X[q]
            post_mu = post_var * (mu_k / (sd * sd) + z / noise_var)
            expected += _GH_W[q] * _interp(table, mu_step, log_sd, max(post_mu, 0.0), post_sd)
        value = (1.0 - p_hit) * (expected - monitor_cost - move_cost * k) + p_hit * (closeness - hit_penalty - move_cost * k)
        if value > best:
            best = value
    return best


@njit(cache=True)
def _gauss_table(m, mu_step, n_mu, log_sd, iterations, tolerance):
    """Value iteration over the (μ, σ) grid, from the stopping values upwards (values only grow)."""
    n_sd = log_sd.shape[0]
    table = np.empty((n_mu, n_sd))
    for i in range(n_mu):
        for j in range(n_sd):
            table[i, j] = _gauss_stop(i * mu_step, math.exp(log_sd[j]), m)
    for _ in range(iterations):
        change = 0.0
        new = np.empty_like(table)
        for i in range(n_mu):
            for j in range(n_sd):
                new[i, j] = max(table[i, j], _gauss_backup(i * mu_step, math.exp(log_sd[j]), m, table, mu_step, log_sd))
                change = max(change, new[i, j] - table[i, j])
        table = new
        if change < tolerance:
            break
    return table


# ----------------------------------------------------------------------------- decisions

@njit(cache=True)
def _shift_alive(belief, first):
    """The belief after ``first`` cells of movement, given no contact; and that chance."""
    g = belief.shape[0]
    alive = 0.0
    for i in range(first, g):
        alive += belief[i]
    out = np.zeros(g)
    if alive > 0.0:
        for i in range(first, g):
            out[i - first] = belief[i] / alive
    return out, alive


@njit(cache=True)
def _known_value(r, m):
    """Best value from a known distance r: n steps (never touching), then stop."""
    best = m[4] * math.exp(-r / m[5])
    n = 1
    while r - n * m[1] > 1e-9:
        value = m[4] * math.exp(-(r - n * m[1]) / m[5]) - m[2] * n
        if value > best:
            best = value
        n += 1
    return best


@njit(cache=True)
def _read_value(belief, grid, cells_per_step, k, m, table, mu_step, log_sd, nodes):
    """Value of "move k steps, then read, then go on well", exact for the move."""
    w, move_cost, monitor_cost = m[0], m[2], m[3]
    first = min(grid.shape[0], k * cells_per_step)
    hit = 0.0
    for i in range(first):
        hit += belief[i] * _hit_value(i, cells_per_step, m)
    shifted, alive = _shift_alive(belief, first)
    if alive <= 1e-15:
        return hit
    expected = 0.0
    if w == 0.0:  # the reading is the distance itself
        for i in range(grid.shape[0]):
            if shifted[i] > 0.0:
                expected += shifted[i] * _known_value(grid[i], m)
    else:
        z, weights, posteriors = _reading_nodes(shifted, grid, w, nodes)
        for j in range(z.shape[0]):
            if weights[j] <= 0.0:
                continue
            mean = 0.0
            for i in range(grid.shape[0]):
                mean += posteriors[j, i] * grid[i]
            var = (grid[1] - grid[0]) ** 2 / 12.0
            for i in range(grid.shape[0]):
                var += posteriors[j, i] * (grid[i] - mean) ** 2
            cont = max(_stop_values(posteriors[j], grid, cells_per_step, m).max(),
                       _interp(table, mu_step, log_sd, mean, math.sqrt(var)))
            expected += weights[j] * cont
    return hit + alive * (expected - monitor_cost - move_cost * k)


@njit(cache=True)
def _decide(belief, grid, cells_per_step, m, candidates, table, mu_step, log_sd, nodes):
    stops = _stop_values(belief, grid, cells_per_step, m)
    best_k = int(np.argmax(stops))
    best = stops[best_k]
    read = False
    for c in range(candidates.shape[0]):
        value = _read_value(belief, grid, cells_per_step, candidates[c], m, table, mu_step, log_sd, nodes)
        if value > best:
            best, best_k, read = value, candidates[c], True
    return best_k, read, best


@njit(cache=True)
def _relaxed_value(belief, grid, cells_per_step, m, nodes):
    """Upper bound on the optimum: as the real problem, but the *second* reading is exact.

    Every k before the first reading; its predictive integrated with density-weighted nodes and
    exact grid posteriors; after it, stop after any k, or move any k and read (exactly).
    """
    w, monitor_cost, move_cost = m[0], m[3], m[2]
    g = grid.shape[0]
    known = np.empty(g)
    for i in range(g):
        known[i] = _known_value(grid[i], m)
    best = _stop_values(belief, grid, cells_per_step, m).max()
    k_max = g // cells_per_step
    for k in range(k_max + 1):
        first = min(g, k * cells_per_step)
        hit = 0.0
        for i in range(first):
            hit += belief[i] * _hit_value(i, cells_per_step, m)
        shifted, alive = _shift_alive(belief, first)
        if alive <= 1e-15:
            best = max(best, hit)
            continue
        expected = 0.0
        if w == 0.0:
            for i in range(g):
                if shifted[i] > 0.0:
                    expected += shifted[i] * known[i]
        else:
            z, weights, posteriors = _reading_nodes(shifted, grid, w, nodes)
            for j in range(z.shape[0]):
                if weights[j] <= 0.0:
                    continue
                post = posteriors[j]
                lo, hi = _support(post)
                stops = _stop_values(post, grid, cells_per_step, m)
                cont = stops.max()
                for k2 in range(stops.shape[0]):
                    f2 = min(g, k2 * cells_per_step)
                    v = 0.0
                    for i in range(lo, hi):
                        if i < f2:
                            v += post[i] * _hit_value(i, cells_per_step, m)
                        else:
                            v += post[i] * (known[i - f2] - monitor_cost - move_cost * k2)
                    cont = max(cont, v)
                expected += weights[j] * cont
        best = max(best, hit + alive * (expected - monitor_cost - move_cost * k))
    return best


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
            self.table = _gauss_table(self.m, self.mu_step, n_mu, self.log_sd, 200, 1e-6)
        else:
            self.table = np.zeros((2, 2))  # unused: with w = 0 the first reading ends the uncertainty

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
        """(steps to move, read afterwards?, expected value of the rest of the trial)."""
        k, read, value = _decide(belief, self.grid, self.cells_per_step, self.m, self.candidates(belief),
                                 self.table, self.mu_step, self.log_sd, self.nodes)
        return int(k), bool(read), float(value)

    def update(self, belief: np.ndarray, reading: float) -> np.ndarray:
        """Exact Bayes update of the grid belief with one reading."""
        if self.noise == 0:
            post = np.zeros_like(belief)
            post[min(len(belief) - 1, int(reading / self.resolution))] = 1.0
            return post
        like = np.array([_likelihood(reading, r, self.noise) for r in self.grid])
        post = belief * like
        total = post.sum()
        return post / total if total > 0 else belief

    def shift(self, belief: np.ndarray, steps: int) -> np.ndarray:
        shifted, _ = _shift_alive(belief, min(len(belief), steps * self.cells_per_step))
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
    best_n, best = 0, model.closeness * math.exp(-distance / model.scale)
    n = 1
    while distance - n * model.step > 1e-9:
        value = model.closeness * math.exp(-(distance - n * model.step) / model.scale) - model.move_cost * n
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
    upper = _relaxed_value(policy.prior, policy.grid, policy.cells_per_step, policy.m, nodes)
    # Both pay SETCOURSEGOAL first; the relaxation's values are relative to the base reward. The
    # grid puts each distance at its cell's centre, at most half a cell from the true one, which
    # can change the closeness reward by at most this much: added so the bound covers it.
    discretisation = params.closeness_reward * (1.0 - math.exp(-policy.resolution / (2 * params.closeness_scale)))
    base = params.base_reward - params.setcourse_cost + discretisation
    fitness = np.array(result.trial_fitness)
    return Bounds(result.test_fitness, float(fitness.std(ddof=1) / math.sqrt(len(fitness))), base + upper,
                  len(fitness), discretisation)
