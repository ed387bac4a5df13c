"""A Bayes policy for the one-dimensional reduction, and bounds on how far it is from optimal.

The reduction: the robot turns to the goal and then only reads (``MONITOR EVA 3``, cost 10),
moves along the line (0.5 per step of 0.1) and stops. Its belief over the remaining distance r
starts from the prior — uniform over the condition's range — and is updated exactly by Bayes'
rule with the sensor's likelihood, Normal(r, w·r) clamped at 0, after every reading; moving k
steps shifts it by 0.1·k, and a robot that touches the obstacle knows it (EVA 1) and stops. The
belief lives on a grid of cell width ``resolution`` (default 0.02, a fifth of a step).

Planning (receding horizon). After each reading the policy chooses k ≥ 0 steps and then either
STOP or read again, maximising the expected fitness of the rest of the trial:

* "move k, then stop" is evaluated exactly on the grid belief, for every k;
* "move k, then read" is evaluated exactly on the grid for the move (hit risk, energy), and the
  value after the reading is estimated by quadrature over the predictive reading distribution,
  with the posterior for each quadrature reading computed exactly on the grid and then summarised
  as a Gaussian for one more level of look-ahead ("read once more, move, stop", in closed form).

This is an approximation of the Bayes-optimal policy. :func:`bounds` states how good it is: the
policy's expected value (a lower bound on the optimum, estimated by simulation), and an upper
bound from an information relaxation — the same problem except that the *second* reading tells
the exact distance — computed on the grid with every k considered. The optimum lies between them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..sim import DEFAULT_PARAMS, SimParams, Trials
from ..sim.policy import MONITOR, MOVE, SETCOURSEGOAL, STOP, Observation, run_policy

# Gauss–Hermite nodes (probabilists': weight exp(-x²/2)), normalised weights.
_GH_X = np.array([-2.3344142183389773, -0.7419637843027259, 0.7419637843027259, 2.3344142183389773])
_GH_W = np.array([0.04587585476806849, 0.4541241452319315, 0.4541241452319315, 0.04587585476806849])
#: Belief quantiles at which the predictive reading distribution is sampled.
_QUANTILES = np.array([0.0625, 0.1875, 0.3125, 0.4375, 0.5625, 0.6875, 0.8125, 0.9375])
#: Safety margins (in posterior standard deviations) of the candidate moves of the inner look-ahead.
_MARGINS = np.array([0.0, 1.0, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 8.0, 11.0])


@dataclass(frozen=True)
class Model:
    """The one-dimensional problem: costs, rewards and the sensor, from SimParams and w."""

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


# ----------------------------------------------------------------------------- compiled core

@njit(cache=True)
def _phi(x):
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


@njit(cache=True)
def _likelihood(z, r, w):
    """p(reading z | distance r): Normal(r, w·r) with the mass below 0 at z = 0."""
    if r <= 0.0:
        return 1.0 if z <= 0.0 else 0.0
    sd = math.sqrt(w * r)
    if z <= 0.0:
        return _phi(-r / sd)
    return math.exp(-0.5 * ((z - r) / sd) ** 2) / sd


@njit(cache=True)
def _stop_values(belief, grid, cells_per_step, m):
    """Expected value (without the SETCOURSEGOAL already paid) of "move k steps, then stop" for
    every k = 0..K, exact on the grid belief. Returns the array over k.

    m = (w, step, move_cost, monitor_cost, closeness, scale, hit_penalty).
    """
    step, move_cost, closeness, scale, hit_penalty = m[1], m[2], m[4], m[5], m[6]
    g = grid.shape[0]
    k_max = g // cells_per_step + 1
    # suffix sums of b·exp(-r/scale) and of b; prefix sums of the hit value b·(closeness − penalty − cost·j)
    e_suffix = np.zeros(g + 1)
    p_suffix = np.zeros(g + 1)
    for i in range(g - 1, -1, -1):
        e_suffix[i] = e_suffix[i + 1] + belief[i] * math.exp(-grid[i] / scale)
        p_suffix[i] = p_suffix[i + 1] + belief[i]
    hit_prefix = np.zeros(g + 1)
    for i in range(g):
        j = i // cells_per_step + 1  # the move that touches
        hit_prefix[i + 1] = hit_prefix[i] + belief[i] * (closeness - hit_penalty - move_cost * j)
    out = np.empty(k_max + 1)
    for k in range(k_max + 1):
        first_alive = min(g, k * cells_per_step)
        alive = closeness * e_suffix[first_alive] * math.exp(k * step / scale) - move_cost * k * p_suffix[first_alive]
        out[k] = alive + hit_prefix[first_alive]
    return out


@njit(cache=True)
def _gauss_stop_at(mu, sd, k, m):
    step, move_cost, closeness, scale, hit_penalty = m[1], m[2], m[4], m[5], m[6]
    s = k * step
    a = sd / scale
    # E[closeness·exp(-(r - s)/scale); r > s] for r ~ N(mu, sd²), plus the hit outcome
    alive = closeness * math.exp((s - mu) / scale + 0.5 * a * a) * _phi((mu - s) / sd - a)
    return alive + _phi((s - mu) / sd) * (closeness - hit_penalty) - move_cost * k


@njit(cache=True)
def _gauss_stop(mu, var, m):
    """Best "move k, then stop" for a Gaussian belief N(mu, var), in closed form for each k.

    The value is unimodal in k: a coarse scan of the plausible range, then a fine one around
    the best coarse point.
    """
    step = m[1]
    sd = math.sqrt(max(var, 1e-12))
    k_hi = int(max(0.0, (mu + sd) / step)) + 1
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
def _gauss_read(mu, var, m):
    """Best of: stop after some moves, or move k, read once more (Gaussian update), then stop."""
    w, step, move_cost, monitor_cost, closeness, hit_penalty = m[0], m[1], m[2], m[3], m[4], m[6]
    best = _gauss_stop(mu, var, m)
    sd = math.sqrt(max(var, 1e-12))
    last = -1
    for c in range(_MARGINS.shape[0]):
        k = int(max(0.0, (mu - _MARGINS[c] * sd) / step))
        if k == last:
            continue
        last = k
        s = k * step
        p_hit = _phi((s - mu) / sd)
        mu_k = mu - s
        if mu_k <= 0.0:
            continue
        noise_var = max(w * mu_k, 1e-12)
        predictive_sd = math.sqrt(var + noise_var)
        post_var = 1.0 / (1.0 / max(var, 1e-12) + 1.0 / noise_var)
        expected = 0.0
        for q in range(_GH_X.shape[0]):
            z = mu_k + predictive_sd * _GH_X[q]
            post_mu = post_var * (mu_k / max(var, 1e-12) + z / noise_var)
            expected += _GH_W[q] * _gauss_stop(post_mu, post_var, m)
        value = (1.0 - p_hit) * (expected - monitor_cost - move_cost * k) + p_hit * (closeness - hit_penalty - move_cost * k)
        if value > best:
            best = value
    return best


@njit(cache=True)
def _quantile(belief, grid, p):
    acc = 0.0
    for i in range(grid.shape[0]):
        acc += belief[i]
        if acc >= p:
            return grid[i]
    return grid[-1]


@njit(cache=True)
def _read_value(belief, grid, cells_per_step, k, m, inner):
    """Exact-move value of "move k, then read", the continuation estimated as described above.

    ``inner`` = 0: after the reading, stop (exact, every k) — used for the information relaxation
    with ``exact_after`` semantics handled by the caller; 1: the Gaussian look-ahead.
    """
    w, step, move_cost, monitor_cost, closeness, hit_penalty = m[0], m[1], m[2], m[3], m[4], m[6]
    g = grid.shape[0]
    first = min(g, k * cells_per_step)
    hit = 0.0
    for i in range(first):
        hit += belief[i] * (closeness - hit_penalty - move_cost * (i // cells_per_step + 1))
    alive_mass = 0.0
    for i in range(first, g):
        alive_mass += belief[i]
    if alive_mass <= 1e-15:
        return hit
    shifted = np.zeros(g)
    for i in range(first, g):
        shifted[i - first] = belief[i] / alive_mass
    lo, hi = _support(shifted)
    expected = 0.0
    post = np.zeros(g)
    for qi in range(_QUANTILES.shape[0]):
        r_q = _quantile(shifted, grid, _QUANTILES[qi])
        sd = math.sqrt(max(w * r_q, 0.0))
        for h in range(_GH_X.shape[0]):
            z = max(0.0, r_q + sd * _GH_X[h])
            total = _posterior(shifted, grid, z, w, lo, hi, post)
            if total <= 0.0:
                continue
            mean = 0.0
            for i in range(lo, hi):
                mean += post[i] * grid[i]
            var = 0.0
            for i in range(lo, hi):
                var += post[i] * (grid[i] - mean) ** 2
            if inner == 0:
                cont = _stop_values(post, grid, cells_per_step, m).max()
            else:
                cont = _gauss_read(mean, var + (grid[1] - grid[0]) ** 2 / 12.0, m)
            expected += _GH_W[h] / _QUANTILES.shape[0] * cont
    return hit + alive_mass * (expected - monitor_cost - move_cost * k)


@njit(cache=True)
def _support(belief):
    """[lo, hi): the cells that carry any probability."""
    lo, hi = 0, belief.shape[0]
    while lo < hi and belief[lo] <= 1e-300:
        lo += 1
    while hi > lo and belief[hi - 1] <= 1e-300:
        hi -= 1
    return lo, hi


@njit(cache=True)
def _posterior(belief, grid, z, w, lo, hi, out):
    """out ← belief × p(z | r), normalised, on the support [lo, hi); zero elsewhere. Returns the
    evidence p(z) (0: the reading is impossible under the belief)."""
    half_cell = 0.5 * (grid[1] - grid[0]) + 1e-12
    out[:] = 0.0
    total = 0.0
    for i in range(lo, hi):
        if w > 0:
            out[i] = belief[i] * _likelihood(z, grid[i], w)
        else:  # a noise-free reading: the cell that contains it
            out[i] = belief[i] if abs(grid[i] - z) <= half_cell else 0.0
        total += out[i]
    if total > 0.0:
        for i in range(lo, hi):
            out[i] /= total
    return total


@njit(cache=True)
def _decide(belief, grid, cells_per_step, m, candidates):
    """(steps to move, read afterwards?) maximising the look-ahead value; also that value."""
    stops = _stop_values(belief, grid, cells_per_step, m)
    best_k = int(np.argmax(stops))
    best = stops[best_k]
    read = False
    for c in range(candidates.shape[0]):
        k = candidates[c]
        value = _read_value(belief, grid, cells_per_step, k, m, 1)
        if value > best:
            best, best_k, read = value, k, True
    return best_k, read, best


@njit(cache=True)
def _relaxed_value(belief, grid, cells_per_step, m, k_max):
    """Upper bound: read now or after up to k_max steps, and the *second* reading is exact.

    Level 1 considers every k, the first reading's posterior is exact on the grid; after it the
    robot may stop after any k, or pay a reading and learn the distance exactly (then it moves to
    the best stopping point). Hence ≥ the value of any policy of the real problem.
    """
    w, step, move_cost, monitor_cost, closeness, scale, hit_penalty = m[0], m[1], m[2], m[3], m[4], m[5], m[6]
    g = grid.shape[0]
    # C[i]: clairvoyant value from a known distance grid[i] (best n with r − n·step > 0)
    clair = np.empty(g)
    for i in range(g):
        best = closeness * math.exp(-grid[i] / scale)
        n = 1
        while grid[i] - n * step > 1e-12:
            v = closeness * math.exp(-(grid[i] - n * step) / scale) - move_cost * n
            if v > best:
                best = v
            n += 1
        clair[i] = best
    best = _stop_values(belief, grid, cells_per_step, m).max()
    for k in range(k_max + 1):
        first = min(g, k * cells_per_step)
        hit = 0.0
        for i in range(first):
            hit += belief[i] * (closeness - hit_penalty - move_cost * (i // cells_per_step + 1))
        alive = 0.0
        for i in range(first, g):
            alive += belief[i]
        if alive <= 1e-15:
            if hit > best:
                best = hit
            continue
        shifted = np.zeros(g)
        for i in range(first, g):
            shifted[i - first] = belief[i] / alive
        lo, hi = _support(shifted)
        expected = 0.0
        post = np.zeros(g)
        for qi in range(_QUANTILES.shape[0]):
            r_q = _quantile(shifted, grid, _QUANTILES[qi])
            sd = math.sqrt(max(w * r_q, 0.0))
            for h in range(_GH_X.shape[0]):
                z = max(0.0, r_q + sd * _GH_X[h])
                if _posterior(shifted, grid, z, w, lo, hi, post) <= 0.0:
                    continue
                exact_next = -1e300
                stops = _stop_values(post, grid, cells_per_step, m)
                cont = stops.max()
                # or: move k2 (hit risk exact), pay a reading, then act knowing the distance
                for k2 in range(stops.shape[0]):
                    f2 = min(g, k2 * cells_per_step)
                    v = 0.0
                    for i in range(lo, hi):
                        p = post[i]
                        if i < f2:
                            v += p * (closeness - hit_penalty - move_cost * (i // cells_per_step + 1))
                        else:
                            v += p * (clair[i - f2] - monitor_cost - move_cost * k2)
                    if v > exact_next:
                        exact_next = v
                if exact_next > cont:
                    cont = exact_next
                expected += _GH_W[h] / _QUANTILES.shape[0] * cont
        value = hit + alive * (expected - monitor_cost - move_cost * k)
        if value > best:
            best = value
    return best


# ----------------------------------------------------------------------------- the policy


class BayesPolicy:
    """The 1-D Bayes policy for one condition (see the module docstring), as a policy hook."""

    def __init__(self, noise: float, distance: tuple[float, float], params: SimParams = DEFAULT_PARAMS,
                 resolution: float = 0.02):
        self.model = Model.of(noise, params)
        self.m = self.model.vector()
        self.cells_per_step = int(round(params.step_length / resolution))
        if abs(self.cells_per_step * resolution - params.step_length) > 1e-9:
            raise ValueError("resolution must divide the step length")
        lo, hi = distance
        self.resolution = resolution
        size = int(math.ceil((hi + params.step_length) / resolution)) + 1
        self.grid = (np.arange(size) + 0.5) * resolution
        edges = np.arange(size + 1) * resolution
        overlap = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None)
        if hi == lo:
            overlap = (np.abs(self.grid - lo) <= resolution / 2).astype(float)
        self.prior = overlap / overlap.sum()
        self.noise = float(noise)

    # -- planning -------------------------------------------------------------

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
        k, read, value = _decide(belief, self.grid, self.cells_per_step, self.m, self.candidates(belief))
        return int(k), bool(read), float(value)

    def update(self, belief: np.ndarray, reading: float) -> np.ndarray:
        """Exact Bayes update with the sensor's likelihood (w = 0: the reading is the distance)."""
        if self.noise == 0:
            post = np.zeros_like(belief)
            post[min(len(belief) - 1, int(reading / self.resolution))] = 1.0
            return post
        like = np.array([_likelihood(reading, r, self.noise) for r in self.grid])
        post = belief * like
        total = post.sum()
        return post / total if total > 0 else belief

    def shift(self, belief: np.ndarray, k: int) -> np.ndarray:
        cells = k * self.cells_per_step
        out = np.zeros_like(belief)
        out[: len(belief) - cells] = belief[cells:]
        total = out.sum()
        return out / total if total > 0 else out

    # -- the hook -------------------------------------------------------------

    def start(self, goal_direction: int) -> None:
        self.belief = self.prior.copy()
        self.known: float | None = None  # w = 0: the exact distance once read
        self.queue: list[str] = [SETCOURSEGOAL]
        self.plan_after: str | None = None
        self.awaiting_reading = False

    def act(self, observation: Observation) -> str:
        if observation.contact:  # touching: nothing can improve on stopping
            return STOP
        if self.awaiting_reading:
            self.awaiting_reading = False
            self.belief = self.update(self.belief, observation.reading)
            if self.noise == 0:
                self.known = observation.reading
        if self.queue:
            action = self.queue.pop(0)
            if action == MOVE:
                self.belief = self.shift(self.belief, 1)
                if self.known is not None:
                    self.known -= self.model.step
            elif action == MONITOR:
                self.awaiting_reading = True
            return action
        if self.known is not None:
            n = _best_known_moves(self.known, self.model)
            self.queue = [MOVE] * n + [STOP]
            self.known = None if n == 0 else self.known
            return self.act(observation) if n else STOP
        if self.plan_after == STOP:
            self.plan_after = None
            return STOP
        k, read, _ = self.decide(self.belief)
        self.queue = [MOVE] * k + ([MONITOR] if read else [])
        self.plan_after = None if read else STOP
        if not self.queue:
            return STOP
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
    test_fitness: float  # mean over the test trials
    trial_fitness: list[float]
    readings: float


def run_bayes(trials: Trials, distance: tuple[float, float], params: SimParams = DEFAULT_PARAMS,
              resolution: float = 0.02) -> BayesResult:
    policy = BayesPolicy(trials.noise, distance, params, resolution)
    traced = run_policy(policy, trials, params, record=False)
    fitness = [t.measures["fitness"] for t in traced]
    return BayesResult(float(np.mean(fitness)), fitness, float(np.mean([t.measures["readings"] for t in traced])))


@dataclass(frozen=True)
class Bounds:
    """Where the Bayes-optimal expected fitness lies, for trials drawn from the condition."""

    policy_value: float  # the policy's mean fitness on ``samples`` simulated trials: ≤ optimum
    policy_standard_error: float
    upper_bound: float  # the information relaxation: ≥ optimum (up to quadrature)
    samples: int

    @property
    def gap(self) -> float:
        """How far the policy may be from Bayes-optimal."""
        return max(0.0, self.upper_bound - self.policy_value)


def bounds(noise: float, distance: tuple[float, float], simulated: Trials, params: SimParams = DEFAULT_PARAMS,
           resolution: float = 0.02) -> Bounds:
    """Lower bound (the policy on ``simulated`` trials) and relaxation upper bound at the prior."""
    policy = BayesPolicy(noise, distance, params, resolution)
    result = run_bayes(simulated, distance, params, resolution)
    k_max = int(math.ceil(distance[1] / params.step_length)) + 1
    upper = _relaxed_value(policy.prior, policy.grid, policy.cells_per_step, policy.m, k_max)
    # The hook pays SETCOURSEGOAL first (from a random heading); the relaxation starts facing the goal.
    base = params.base_reward - params.setcourse_cost
    fitness = np.array(result.trial_fitness)
    return Bounds(result.test_fitness, float(fitness.std(ddof=1) / math.sqrt(len(fitness))), base + upper, len(fitness))
