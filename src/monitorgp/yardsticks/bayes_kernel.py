"""The compiled numerics of the Bayes policy (:mod:`.bayes`): plain numba functions over arrays.

* exact pieces on the grid belief: the sensor's likelihood, the value of "move k, then stop" for
  every k, the quadrature of the next reading with its exact grid posteriors;
* the Gaussian DP: the value table V(μ, σ) of a Gaussian belief, by value iteration;
* the decisions that combine the two (:func:`decide`), and the information relaxation behind
  the upper bound (:func:`relaxed_value`).

Every compiled function of the policy lives in this one file, on purpose: numba's cache
(``cache=True``) is invalidated only when the cached function's own file changes, and a caller
keeps the compiled code of its callees; a callee in another file could be edited and its callers
would go on loading the old code from the cache.

The code is written in loops over scalars, not numpy's array expressions (``a /= x``, ``a.max()``):
the same numbers, and it compiles in a fraction of the time (each array expression makes numba
compile a broadcasting kernel of its own), which a fresh installation waits for.

Most functions take the problem as one vector m = (w, step, move_cost, monitor_cost, closeness,
scale, hit_penalty), :meth:`.bayes.Model.vector`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Probabilists' Gauss–Hermite nodes and normalised weights (6 points).
_GH_X = np.array([-3.324257433552119, -1.889175877753711, -0.6167065901925942, 0.6167065901925942,
                  1.889175877753711, 3.324257433552119])
_GH_W = np.array([0.002555784402056249, 0.08861574604191454, 0.40882846955602925, 0.40882846955602925,
                  0.08861574604191454, 0.002555784402056249])
#: Safety margins (in standard deviations) of the candidate moves of the Gaussian DP.
_MARGINS = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 8.0, 11.0])


# ----------------------------------------------------------------------------- exact grid pieces
# m = (w, step, move_cost, monitor_cost, closeness, scale, hit_penalty)

@njit(cache=True)
def _phi(x):
    return 0.5 * math.erfc(-x / math.sqrt(2.0))


@njit(cache=True)
def likelihood(z, r, w):
    """p(reading z | distance r) for w > 0: Normal(r, w·r) density, or at z = 0 the clamped mass."""
    sd = math.sqrt(w * r)
    if z <= 0.0:
        return _phi(-r / sd)
    return math.exp(-0.5 * ((z - r) / sd) ** 2) / (sd * math.sqrt(2.0 * math.pi))


@njit(cache=True)
def likelihoods(z, grid, w):
    """:func:`likelihood` of reading z at every distance of the grid."""
    out = np.empty(grid.shape[0])
    for i in range(grid.shape[0]):
        out[i] = likelihood(z, grid[i], w)
    return out


@njit(cache=True)
def _hit_value(i, cells_per_step, m):
    """Value of a trial whose distance lies in cell i when the robot walks into the obstacle."""
    return m[4] - m[6] - m[2] * (i // cells_per_step + 1)


@njit(cache=True)
def _decay(grid, m):
    """exp(-r/scale) of every grid distance: computed once per decision, not once per belief."""
    out = np.empty(grid.shape[0])
    for i in range(grid.shape[0]):
        out[i] = math.exp(-grid[i] / m[5])
    return out


@njit(cache=True)
def _stop_values(belief, grid, cells_per_step, m, decay):
    """Expected value of "move k steps, then stop", for every k, exact on the grid belief
    (``decay`` is :func:`_decay` of the grid)."""
    step, move_cost, closeness, scale = m[1], m[2], m[4], m[5]
    g = grid.shape[0]
    e_suffix = np.zeros(g + 1)  # Σ_{i ≥ j} b_i·exp(-r_i/scale)
    p_suffix = np.zeros(g + 1)  # Σ_{i ≥ j} b_i
    for i in range(g - 1, -1, -1):
        e_suffix[i] = e_suffix[i + 1] + belief[i] * decay[i]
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
def _largest(values):
    """(index, value) of the largest of ``values``, the first on a tie (np.argmax, and .max())."""
    best = 0
    for i in range(1, values.shape[0]):
        if values[i] > values[best]:
            best = i
    return best, values[best]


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
    # likelihood()'s arithmetic, with each cell's standard deviation and normaliser computed once
    # for all nodes rather than once per node: the same numbers, a fraction of the square roots.
    sd = np.empty(g)
    norm = np.empty(g)
    for i in range(lo, hi):
        sd[i] = math.sqrt(w * grid[i])
        norm[i] = sd[i] * math.sqrt(2.0 * math.pi)
    for j in range(count + 1):
        total = 0.0
        for i in range(lo, hi):
            if z[j] <= 0.0:
                p = belief[i] * _phi(-grid[i] / sd[i])
            else:
                p = belief[i] * (math.exp(-0.5 * ((z[j] - grid[i]) / sd[i]) ** 2) / norm[i])
            posteriors[j, i] = p
            total += p
        if total > 0.0:
            for i in range(lo, hi):
                posteriors[j, i] /= total
        weights[j] = total if j == 0 else total * width
    s = 0.0
    for j in range(count + 1):
        s += weights[j]
    if s > 0.0:
        for j in range(count + 1):
            weights[j] /= s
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
def _gauss_backup(mu, sd, m, table, mu_step, log_sd, stop):
    """Value of N(mu, sd²): stop after the best k (worth ``stop``, :func:`_gauss_stop`), or move k,
    read, and continue (from ``table``)."""
    w, step, move_cost, monitor_cost, closeness, hit_penalty = m[0], m[1], m[2], m[3], m[4], m[6]
    best = stop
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
def gauss_table(m, mu_step, n_mu, log_sd, iterations, tolerance):
    """Value iteration over the (μ, σ) grid, from the stopping values upwards (values only grow)."""
    n_sd = log_sd.shape[0]
    # The stopping values do not depend on the table: computed once, not once per iteration.
    stops = np.empty((n_mu, n_sd))
    for i in range(n_mu):
        for j in range(n_sd):
            stops[i, j] = _gauss_stop(i * mu_step, math.exp(log_sd[j]), m)
    table = np.empty((n_mu, n_sd))
    for i in range(n_mu):
        for j in range(n_sd):
            table[i, j] = stops[i, j]
    for _ in range(iterations):
        change = 0.0
        new = np.empty((n_mu, n_sd))
        for i in range(n_mu):
            for j in range(n_sd):
                new[i, j] = max(table[i, j], _gauss_backup(i * mu_step, math.exp(log_sd[j]), m, table, mu_step,
                                                           log_sd, stops[i, j]))
                change = max(change, new[i, j] - table[i, j])
        table = new
        if change < tolerance:
            break
    return table


# ----------------------------------------------------------------------------- decisions

@njit(cache=True)
def shift_alive(belief, first):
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
def _read_value(belief, grid, cells_per_step, k, m, table, mu_step, log_sd, nodes, decay):
    """Value of "move k steps, then read, then go on well", exact for the move."""
    w, move_cost, monitor_cost = m[0], m[2], m[3]
    first = min(grid.shape[0], k * cells_per_step)
    hit = 0.0
    for i in range(first):
        hit += belief[i] * _hit_value(i, cells_per_step, m)
    shifted, alive = shift_alive(belief, first)
    if alive <= 1e-15:
        return hit
    expected = 0.0
    if w == 0.0:  # the reading is the distance itself
        for i in range(grid.shape[0]):
            if shifted[i] > 0.0:
                expected += shifted[i] * _known_value(grid[i], m)
    else:
        z, weights, posteriors = _reading_nodes(shifted, grid, w, nodes)
        # Outside the belief's support every posterior is exactly 0, adding nothing to a sum.
        lo, hi = _support(shifted)
        for j in range(z.shape[0]):
            if weights[j] <= 0.0:
                continue
            mean = 0.0
            for i in range(lo, hi):
                mean += posteriors[j, i] * grid[i]
            var = (grid[1] - grid[0]) ** 2 / 12.0
            for i in range(lo, hi):
                var += posteriors[j, i] * (grid[i] - mean) ** 2
            cont = max(_largest(_stop_values(posteriors[j], grid, cells_per_step, m, decay))[1],
                       _interp(table, mu_step, log_sd, mean, math.sqrt(var)))
            expected += weights[j] * cont
    return hit + alive * (expected - monitor_cost - move_cost * k)


@njit(cache=True)
def decide(belief, grid, cells_per_step, m, candidates, table, mu_step, log_sd, nodes):
    """(k, read?, value): the best "move k, then stop" over every k, or "move k, then read"
    over the ``candidates`` k if one is better."""
    decay = _decay(grid, m)
    best_k, best = _largest(_stop_values(belief, grid, cells_per_step, m, decay))
    read = False
    for c in range(candidates.shape[0]):
        value = _read_value(belief, grid, cells_per_step, candidates[c], m, table, mu_step, log_sd, nodes, decay)
        if value > best:
            best, best_k, read = value, candidates[c], True
    return best_k, read, best


@njit(cache=True)
def relaxed_value(belief, grid, cells_per_step, m, nodes):
    """Upper bound on the optimum: as the real problem, but the *second* reading is exact.

    Every k before the first reading; its predictive integrated with density-weighted nodes and
    exact grid posteriors; after it, stop after any k, or move any k and read (exactly).
    """
    w, monitor_cost, move_cost = m[0], m[3], m[2]
    g = grid.shape[0]
    known = np.empty(g)
    for i in range(g):
        known[i] = _known_value(grid[i], m)
    decay = _decay(grid, m)
    best = _largest(_stop_values(belief, grid, cells_per_step, m, decay))[1]
    k_max = g // cells_per_step
    for k in range(k_max + 1):
        first = min(g, k * cells_per_step)
        hit = 0.0
        for i in range(first):
            hit += belief[i] * _hit_value(i, cells_per_step, m)
        shifted, alive = shift_alive(belief, first)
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
                stops = _stop_values(post, grid, cells_per_step, m, decay)
                cont = _largest(stops)[1]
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
