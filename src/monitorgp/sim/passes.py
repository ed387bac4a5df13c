"""Repeated passes for the compiled kernel: the exact fast path at a loop's end.

When a pass of a loop ends in the state it began in, every further pass may repeat it exactly;
run_trial then adds those that fit whole in the step budget at once
(:func:`skip_repeated_passes`) instead of running their commands. The state at the start of a
pass is kept in a row of ``pass_int`` / ``pass_float`` (:func:`save_pass`), indexed by ``P_*``;
:func:`repeatable_suffixes` and :func:`energy_sums_exact` say where and when this is allowed.
"""

from __future__ import annotations

import math

from numba import njit

from .layout import (
    K_BUDGET,
    K_COST_MONITOR,
    K_COST_MOVE,
    K_COST_SETCOURSE,
    K_COST_TURN,
    MONITOR,
    TURNLEFT,
    TURNRIGHT,
)
from .world import HEADING_DX, HEADING_DY

# The state at the start of a loop's pass (run_trial's pass_int / pass_float).
(P_STEPS, P_HEADING, P_ENABLED, P_PENDING, P_READINGS, P_HITS, P_LOUD_MOVES, P_MOVES, P_PR_MOVES, P_MONITORS,
 P_INT_COUNT) = range(11)
P_X, P_Y, P_TRAVELLED, P_PR_TRAVELLED, P_PR_UNITS, P_ENERGY, P_MONITOR_ENERGY, P_FLOAT_COUNT = range(8)


@njit(cache=True)
def can_repeat(op, a):
    """Whether a command can leave the state as it found it, but for steps and spending: not a
    turn (it changes the heading) nor a range reading (it draws noise and changes EVA 3)."""
    return not (op == TURNLEFT or op == TURNRIGHT or (op == MONITOR and a == 3))  # noqa: SIM109


@njit(cache=True)
def repeatable_suffixes(ops, argument, main_end, handler_start, handler_end, out):
    """out[j]: every command from j to the end of j's segment can repeat (:func:`can_repeat`),
    so a LOOP at p may have passes that repeat exactly if out[p + 1]. Segments are disjoint;
    positions outside every segment, and the end of the genome, stay False."""
    out[:] = False
    for s in range(handler_start.shape[0] + 1):
        if s == 0:
            lo, hi = 0, main_end
        else:
            lo, hi = handler_start[s - 1], handler_end[s - 1]
        repeatable = True
        for j in range(hi - 1, lo - 1, -1):
            repeatable = repeatable and can_repeat(ops[j], argument[j])
            out[j] = repeatable


@njit(cache=True)
def energy_sums_exact(kp):
    """Whether every sum of costs a trial can spend is exact in floating point: each cost a
    multiple of 2^-10 and the budget's worth of the largest below 2^43 (so every partial sum
    has at most 53 significant bits)."""
    largest = 0.0
    for k in (K_COST_MOVE, K_COST_TURN, K_COST_SETCOURSE, K_COST_MONITOR):
        scaled = kp[k] * 1024.0
        if scaled != math.floor(scaled):
            return False
        largest = max(largest, abs(kp[k]))
    return largest * kp[K_BUDGET] < 2.0**43


@njit(cache=True)
def save_pass(pi, pf, steps, heading, enabled, pending, readings, hits, loud_moves, moves, pr_moves, monitors,
              x, y, travelled, pr_travelled, pr_units, energy, monitor_energy):
    """Keep the state at the start of a pass in ``pi`` / ``pf`` (a loop's rows of pass_int /
    pass_float)."""
    pi[P_STEPS] = steps
    pi[P_HEADING] = heading
    pi[P_ENABLED] = enabled
    pi[P_PENDING] = pending
    pi[P_READINGS] = readings
    pi[P_HITS] = hits
    pi[P_LOUD_MOVES] = loud_moves
    pi[P_MOVES] = moves
    pi[P_PR_MOVES] = pr_moves
    pi[P_MONITORS] = monitors
    pf[P_X] = x
    pf[P_Y] = y
    pf[P_TRAVELLED] = travelled
    pf[P_PR_TRAVELLED] = pr_travelled
    pf[P_PR_UNITS] = pr_units
    pf[P_ENERGY] = energy
    pf[P_MONITOR_ENERGY] = monitor_energy


@njit(cache=True)
def skip_repeated_passes(pi, pf, left, budget, step_length, quiet_limit, steps, heading, enabled, pending,
                         readings, hits, loud_moves, moves, pr_moves, monitors, x, y, travelled, pr_travelled,
                         pr_units, energy, monitor_energy):
    """At the end of a loop's pass that began in the state ``pi`` / ``pf`` (:func:`save_pass`),
    with ``left`` passes to go: skip the next passes that repeat it exactly and fit whole in the
    budget (:func:`repeated_passes` says how many, and where they leave the robot). Returns
    ``left``, ``steps``, ``moves``, ``pr_moves``, ``monitors``, ``x``, ``y``, ``travelled``,
    ``pr_travelled``, ``energy``, ``monitor_energy`` after them.

    Exact: a repeated pass spends what the first did, so the counts grow by the pass's count
    times the passes skipped. Energy too, in one product: run_trial saves passes only when
    every cost is a multiple of 2^-10 and the sums stay far below 2^43
    (:func:`energy_sums_exact`), so every partial sum is exact and adding the pass's spending
    once per pass would give the same number.
    """
    skipped, x, y, travelled, pr_travelled = repeated_passes(
        pi, pf, left, steps, budget, x, y, heading, travelled, pr_travelled, pr_units, enabled, pending,
        readings, hits, loud_moves, moves, pr_moves, step_length, quiet_limit)
    if skipped > 0:
        steps += skipped * (steps - pi[P_STEPS])
        moves += skipped * (moves - pi[P_MOVES])
        pr_moves += skipped * (pr_moves - pi[P_PR_MOVES])
        monitors += skipped * (monitors - pi[P_MONITORS])
        energy += skipped * (energy - pf[P_ENERGY])
        monitor_energy += skipped * (monitor_energy - pf[P_MONITOR_ENERGY])
        left -= skipped
    return left, steps, moves, pr_moves, monitors, x, y, travelled, pr_travelled, energy, monitor_energy


@njit(cache=True)
def repeated_passes(pi, pf, left, steps, budget, x, y, heading, travelled, pr_travelled, pr_units, enabled, pending,
                    readings, hits, loud_moves, moves, pr_moves, step_length, quiet_limit):
    """How many of a loop's ``left`` further passes repeat the pass that just ended exactly and
    fit whole in the budget; and the position and distances after them.

    ``pi``/``pf`` hold the state at the pass's start. The pass is repeated exactly if it ends
    with the switches, pending interrupts, heading, readings, hits and PR units it began with
    (the EVAs follow from those: EVA 0 and 1 from the position, EVA 3 from the readings), and
    either
      * it did not move: the next passes do the very same, or
      * it moved only by quiet MOVEs (more than a step from the obstacle, beyond quiet_limit:
        each goes its full length in the one heading the pass keeps, and touches nothing):
        the next pass does the same as long as each of its MOVEs starts quiet too, which is
        checked move by move; the position and the distances are added in the same order the
        commands would add them.
    The body holds no turn and no range reading (repeatable_suffixes); a handler cannot run in
    such a pass, since no EVA changes.
    """
    if not (heading == pi[P_HEADING] and enabled == pi[P_ENABLED] and pending == pi[P_PENDING]
            and readings == pi[P_READINGS] and hits == pi[P_HITS] and pr_units == pf[P_PR_UNITS]):
        return 0, x, y, travelled, pr_travelled
    whole = (budget - steps) // (steps - pi[P_STEPS])
    if whole > left:
        whole = left
    if x == pf[P_X] and y == pf[P_Y] and travelled == pf[P_TRAVELLED] and pr_travelled == pf[P_PR_TRAVELLED]:
        return whole, x, y, travelled, pr_travelled
    if loud_moves != pi[P_LOUD_MOVES]:
        return 0, x, y, travelled, pr_travelled
    pass_moves = moves - pi[P_MOVES]
    pass_pr_moves = pr_moves - pi[P_PR_MOVES]
    step_x = HEADING_DX[heading] * step_length
    step_y = HEADING_DY[heading] * step_length
    skipped = 0
    while skipped < whole:
        next_x = x
        next_y = y
        for _ in range(pass_moves):
            if max(abs(next_x), abs(next_y)) <= quiet_limit:
                return skipped, x, y, travelled, pr_travelled
            next_x = next_x + step_x
            next_y = next_y + step_y
        x = next_x
        y = next_y
        for _ in range(pass_moves):
            travelled += step_length
        for _ in range(pass_pr_moves):
            pr_travelled += step_length
        skipped += 1
    return skipped, x, y, travelled, pr_travelled
