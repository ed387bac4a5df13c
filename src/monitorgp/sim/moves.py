"""MOVE for the compiled kernel: its meaning (:func:`move`), written once, and the exact fast path
of a loop whose whole body is one MOVE (:func:`straight_run`, :func:`quiet_stretch`).

The state a MOVE changes travels as plain scalars, in one order everywhere ("the move state"):
``x, y, contact, reached, hits, pending, energy, moves, travelled, loud_moves, pr_moves,
pr_travelled, pr_units, unit_pending``. numba keeps them in registers, which arrays or records
would not. The functions run per MOVE are inlined (``inline="always"``) and take no array: numba
counts a reference to an array argument of an inlined function on each call.
"""

from __future__ import annotations

from numba import njit

from .geometry import EPS, move_point, near_goal, touching
from .layout import K_COST_MOVE, K_GOAL_RADIUS, K_HALF, K_STEP
from .world import HEADING_DX, HEADING_DY


@njit(cache=True, inline="always")
def motion_constants(kp, goal_x, goal_y):
    """What every MOVE of a trial reads: (step_length, half, quiet_limit, move_cost, goal_x,
    goal_y, goal_radius).

    quiet_limit: beyond this max-norm a MOVE cannot reach the obstacle: move_point's test, with a
    margin of EPS so that the position after the move is, despite rounding, still out of contact.
    A MOVE that starts beyond it is *quiet*.
    """
    step_length = kp[K_STEP]
    half = kp[K_HALF]
    return (step_length, half, half + step_length + 2 * EPS, kp[K_COST_MOVE], goal_x, goal_y,
            kp[K_GOAL_RADIUS])


@njit(cache=True, inline="always")
def move(x, y, contact, reached, hits, pending, energy, moves, travelled, loud_moves, pr_moves, pr_travelled,
         pr_units, unit_pending, heading, enabled, in_pr, motion):
    """MOVE: the meaning of one MOVE command; returns the move state after it.

    * The robot steps ``step_length`` along its heading, stopping where it touches the obstacle
      (move_point); it costs ``move_cost`` and counts as a move of the distance it went.
    * Coming into contact is a hit. ``contact`` is EVA 1, ``reached`` (in contact within the goal
      radius of the goal) EVA 0; each that changes leaves its interrupt pending if enabled.
    * Inside a proportional-reduction loop (``in_pr``) the distance also counts as PR distance,
      and the units of the last reading (``unit_pending``) are counted once, by the first move.
    * ``loud_moves`` counts the MOVEs that start within quiet_limit (motion_constants): the
      repeated-pass shortcut needs to know that a pass's MOVEs were all quiet.

    ``motion`` is :func:`motion_constants`.
    """
    step_length, half, quiet_limit, move_cost, goal_x, goal_y, goal_radius = motion
    if max(abs(x), abs(y)) <= quiet_limit:
        loud_moves += 1
    x, y, moved = move_point(x, y, heading, step_length, half)
    energy += move_cost
    moves += 1
    travelled += moved
    if in_pr:
        pr_travelled += moved
        pr_moves += 1
        pr_units += unit_pending
        unit_pending = 0.0
    now_contact = touching(x, y, half)
    if now_contact and not contact:
        hits += 1
    if now_contact != contact:
        contact = now_contact
        pending |= 2 & enabled
    now_reached = contact and near_goal(x, y, goal_x, goal_y, goal_radius)
    if now_reached != reached:
        reached = now_reached
        pending |= 1 & enabled
    return (x, y, contact, reached, hits, pending, energy, moves, travelled, loud_moves, pr_moves,
            pr_travelled, pr_units, unit_pending)


@njit(cache=True, inline="always")
def straight_run(left, steps, budget, interruptible, x, y, contact, reached, hits, pending, energy, moves,
                 travelled, loud_moves, pr_moves, pr_travelled, pr_units, unit_pending, heading, enabled, in_pr,
                 motion):
    """A loop whose whole body is one MOVE, from a MOVE whose step is counted: that MOVE and its
    further repetitions, for as long as the interpreter would do nothing else. Returns the
    loop's ``left`` (its stack entry), ``steps`` and the move state. With ``left`` 1 it is that
    one MOVE: run_trial runs every MOVE through here, so that the code of :func:`move` is
    compiled once (numba inlines these functions; an array argument would cost a reference
    count per call, hence none).

    Exact: it runs what the interpreter runs, command for command. Each MOVE is :func:`move`;
    each end of the body is the loop's end (one repetition fewer, no step) followed by the next
    MOVE's step. It stops where the interpreter would do anything else: after the loop's last
    MOVE (``left`` 1: run_trial's segment end then leaves the loop), when the budget is spent
    (run_trial's budget test ends the trial), or after a MOVE in the main program
    (``interruptible``) that left an enabled interrupt pending (run_trial serves it; within a
    handler, changes wait for its return, so the run goes on). Out of contact, stretches of
    quiet MOVEs are run by :func:`quiet_stretch`, which adds the same numbers in the same order.
    """
    while True:
        (x, y, contact, reached, hits, pending, energy, moves, travelled, loud_moves, pr_moves, pr_travelled,
         pr_units, unit_pending) = move(x, y, contact, reached, hits, pending, energy, moves, travelled,
                                        loud_moves, pr_moves, pr_travelled, pr_units, unit_pending, heading,
                                        enabled, in_pr, motion)
        if left <= 1 or steps >= budget:
            break
        if interruptible and (pending & enabled) != 0:
            break  # run_trial serves it after this MOVE
        left -= 1  # the loop's end: one repetition fewer,
        steps += 1  # and the MOVE again
        if not contact:
            left, steps, x, y, energy, moves, travelled, pr_moves, pr_travelled, run_over = quiet_stretch(
                left, steps, budget, x, y, energy, moves, travelled, pr_moves, pr_travelled, heading, in_pr,
                motion)
            if run_over:
                break
    return (left, steps, x, y, contact, reached, hits, pending, energy, moves, travelled, loud_moves, pr_moves,
            pr_travelled, pr_units, unit_pending)


@njit(cache=True, inline="always")
def quiet_stretch(left, steps, budget, x, y, energy, moves, travelled, pr_moves, pr_travelled, heading, in_pr,
                  motion):
    """Within a straight run, out of contact, from a MOVE whose step is counted: the MOVEs that
    start quiet (beyond quiet_limit), with the loop's ends between them. Returns ``left``,
    ``steps``, what they change, and whether the run is over (the loop's last MOVE, or the
    budget, as in :func:`straight_run`); otherwise the pending MOVE is not quiet.

    Exact: a quiet MOVE fails move_point's contact test, so it goes its full length
    (x + dx·step, the same product); the margin of quiet_limit keeps it out of contact despite
    rounding, so it makes no hit and changes neither EVA 1 nor EVA 0 (reached needs contact): no
    interrupt becomes pending. In a PR loop the run's first MOVE, a full one, has already
    counted the reading's units (``unit_pending`` is 0), and a quiet MOVE is not loud. What is
    left of :func:`move` is the position and the counters, added here in its order.
    """
    step_length = motion[0]
    quiet_limit = motion[2]
    move_cost = motion[3]
    dx = HEADING_DX[heading]
    dy = HEADING_DY[heading]
    while max(abs(x), abs(y)) > quiet_limit:
        x = x + dx * step_length
        y = y + dy * step_length
        energy += move_cost
        moves += 1
        travelled += step_length
        if in_pr:
            pr_travelled += step_length
            pr_moves += 1
        if left <= 1 or steps >= budget:
            return left, steps, x, y, energy, moves, travelled, pr_moves, pr_travelled, True
        left -= 1
        steps += 1
    return left, steps, x, y, energy, moves, travelled, pr_moves, pr_travelled, False
