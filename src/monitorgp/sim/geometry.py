"""The world's geometry for the compiled kernel: the obstacle, one step of motion, contact, the
goal's radius and the range sensor.

numba code over scalars (compiled, or interpreted under ``NUMBA_DISABLE_JIT=1``); the kernel and
the policy hook (:mod:`monitorgp.sim.policy`) both move the robot with these functions.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .world import HEADING_DX, HEADING_DY

#: Tolerance of every geometric and threshold comparison: positions accumulate rounding error
#: (40 MOVEs of 0.1 from 10.0 must read as 6.0, not 5.999…), which stays far below this.
EPS = 1e-9


@njit(cache=True)
def ray_entry(x, y, dx, dy, half):
    """Distance along (dx, dy) from (x, y) at which the ray enters the obstacle, or inf.

    A ray that only slides along a face or grazes a corner (never reaches the interior) does not
    enter; one that starts touching a face and points into it enters at distance 0.
    """
    inner = half - EPS
    t0 = -np.inf
    t1 = np.inf
    if dx == 0.0:
        if x <= -inner or x >= inner:
            return np.inf
    else:
        a = (-inner - x) / dx
        b = (inner - x) / dx
        t0 = max(t0, min(a, b))
        t1 = min(t1, max(a, b))
    if dy == 0.0:
        if y <= -inner or y >= inner:
            return np.inf
    else:
        a = (-inner - y) / dy
        b = (inner - y) / dy
        t0 = max(t0, min(a, b))
        t1 = min(t1, max(a, b))
    if t1 <= max(t0, 0.0):
        return np.inf
    entry = 0.0
    if dx != 0.0:
        entry = max(entry, min((-half - x) / dx, (half - x) / dx))
    if dy != 0.0:
        entry = max(entry, min((-half - y) / dy, (half - y) / dy))
    return entry


@njit(cache=True)
def move_point(x, y, heading, step_length, half):
    """One MOVE from (x, y): the new position and the distance actually moved.

    A move that would enter the obstacle stops where it touches it; pressing on while touching
    moves nothing.
    """
    dx = HEADING_DX[heading]
    dy = HEADING_DY[heading]
    moved = step_length
    if max(abs(x), abs(y)) <= half + step_length + EPS:  # only then can the step touch it
        entry = ray_entry(x, y, dx, dy, half)
        if entry < step_length:
            moved = entry
    return x + dx * moved, y + dy * moved, moved


@njit(cache=True)
def touching(x, y, half):
    """Whether the robot touches the obstacle (it is never inside, so: on its boundary)."""
    return max(abs(x), abs(y)) <= half + EPS


@njit(cache=True)
def near_goal(x, y, goal_x, goal_y, radius):
    return math.sqrt((x - goal_x) ** 2 + (y - goal_y) ** 2) <= radius + EPS


@njit(cache=True)
def range_reading(x, y, heading, half, sensor_range, noise, normal):
    """The range sensor: true distance t along the heading plus Normal(0, noise·t), clamped at 0;
    exactly the sensor range when the obstacle is not within it. ``normal`` is a standard normal.
    """
    true_distance = ray_entry(x, y, HEADING_DX[heading], HEADING_DY[heading], half)
    if true_distance > sensor_range:
        return sensor_range
    reading = true_distance + math.sqrt(noise * true_distance) * normal
    return reading if reading > 0.0 else 0.0
