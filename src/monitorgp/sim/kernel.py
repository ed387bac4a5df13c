"""The compiled interpreter: the one implementation of the model's semantics.

Everything here is plain numba-compatible Python over numpy arrays, so the same code runs
compiled (the default) and interpreted under ``NUMBA_DISABLE_JIT=1`` (tests, coverage,
debugging). Callers use :mod:`monitorgp.sim.evaluate`, which prepares the arrays.

Execution model (docs/model.md has the full story):

* a segment (main program or handler) is a half-open range of commands; a LOOP's body runs from
  the next command to the end of its segment, so nested loops are nested suffixes;
* each executed command costs one step of the budget; a LOOP header costs one step per entry,
  repeating its body costs nothing;
* after each command, a pending interrupt of an enabled EVA runs its handler (lowest EVA
  first); handlers do not interrupt each other, changes during a handler are served after it.

The module reads top down: the array layouts and opcodes; the geometry; MOVE; the repeated
passes; the interpreter loop. :func:`run_genome` runs a genome's trials, and its loop is the
interpreter: each command's meaning is in its branch, MOVE's in :func:`move`. Exact fast paths
give the same numbers as running every command (``trace`` takes none):

* a loop whose whole body is one MOVE runs as a straight run (:func:`straight_run`,
  :func:`quiet_stretch`), one whose body is one turn turns through its passes in one step;
* passes of a loop that repeat the one before exactly are multiplied out at the loop's end,
  still passes whatever they do (readings that draw no noise included: at contact a reading is
  exactly 0, with nothing ahead the sensor's range, with w = 0 the distance), moving ones while
  they keep their heading and walk in the open (:func:`quiet_passes`, :func:`misses_ahead`).

The evaluator (:mod:`monitorgp.sim.evaluator`) runs :func:`evaluate_genomes` on pieces of a batch
from threads of its own (the kernel runs without the GIL).

Why one module of about 800 lines, not five: numba's cache (``cache=True``) notices only a change
in the file of the function it compiled, so a compiled function that calls a compiled function
of another file goes on running the old code after that file is edited, silently
(tests/test_simulator.py checks that no compiled function here calls one of another module).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .world import HEADING_DX, HEADING_DY

# ============================================================================= layouts and opcodes

# The numbers the compiled kernel shares with its callers: where each parameter, measure and
# trace field sits in its array, the end reasons, and the opcodes.
#
# Plain module-level ints: numba folds them into the compiled code as constants; callers look
# them up here (``kernel.M_READINGS``).

# Indices into the kernel parameter vector (SimParams.kernel_vector).
K_STEP = 0
K_HALF = 1
K_RANGE = 2
K_GOAL_RADIUS = 3
K_NOISE = 4
K_COST_MOVE = 5
K_COST_TURN = 6
K_COST_SETCOURSE = 7
K_COST_MONITOR = 8
K_BASE = 9
K_CLOSENESS = 10
K_SCALE = 11
K_HIT_PENALTY = 12
K_BUDGET = 13
K_LOOP_CAP = 14

# Columns of the per-trial measures.
MEASURE_NAMES = (
    "fitness",
    "final_distance",
    "hits",
    "monitors",  # MONITOR commands executed (any EVA)
    "readings",  # MONITOR EVA 3 executed: range readings taken
    "monitor_cost",  # energy spent on MONITOR
    "energy",  # all energy spent
    "steps",  # executed commands
    "moves",  # executed MOVEs
    "distance_travelled",
    "pr_distance",  # distance moved inside a LOOP EVA 3 whose count came from a reading
    "pr_units",  # sum of floor(reading) over readings followed by such moves
    "end_reason",  # END_OF_PROGRAM, END_STOP or END_BUDGET (END_WIDER never leaves the evaluator)
)
(
    M_FITNESS,
    M_FINAL_DISTANCE,
    M_HITS,
    M_MONITORS,
    M_READINGS,
    M_MONITOR_COST,
    M_ENERGY,
    M_STEPS,
    M_MOVES,
    M_DISTANCE,
    M_PR_DISTANCE,
    M_PR_UNITS,
    M_END_REASON,
) = range(len(MEASURE_NAMES))
END_OF_PROGRAM, END_STOP, END_BUDGET = 0, 1, 2
#: The trial stopped where a reading needed an error beyond its noise table's width: the
#: evaluator draws the table in full and runs the batch again (world.Trials.widened).
END_WIDER = 3

# Columns of a trace event (one per executed command).
TRACE_NAMES = ("step", "segment", "pc", "op", "value", "x", "y", "heading", "energy", "hits")
T_STEP, T_SEGMENT, T_PC, T_OP, T_VALUE, T_X, T_Y, T_HEADING, T_ENERGY, T_HITS = range(len(TRACE_NAMES))
SEGMENT_MAIN = -1  # T_SEGMENT holds the EVA number of the running handler, or this

# Opcodes (mirrors monitorgp.language.Op; plain ints so numba folds them into the code).
NOP, MOVE, TURNLEFT, TURNRIGHT, SETCOURSEGOAL, MONITOR = 0, 1, 2, 3, 4, 5
LOOP_TIMES, LOOP_EVA, IF_STOP, ENABLE, DISABLE = 6, 7, 8, 9, 10
# The EVAs (mirrors monitorgp.language's EVA_* names): reached, contact, the goal's direction,
# the range sensor's last reading.
EVA_REACHED, EVA_CONTACT, EVA_GOAL_DIRECTION, EVA_OBSTACLE_AHEAD = 0, 1, 2, 3


# ============================================================================= the geometry

# The world's geometry for the compiled kernel: the obstacle, one step of motion, contact, the
# goal's radius and the range sensor.
#
# numba code over scalars (compiled, or interpreted under ``NUMBA_DISABLE_JIT=1``); the kernel and
# the policy hook (:mod:`monitorgp.sim.policy`) both move the robot with these functions.

#: Tolerance of every geometric and threshold comparison: positions accumulate rounding error
#: (40 MOVEs of 0.1 from 10.0 must read as 6.0, not 5.999…), which stays far below this.
EPS = 1e-9


@njit(cache=True, inline="always")
def _over(value, d, axis):
    """value / d, for a heading's component d. Along an axis the component is 0 or ±1, and
    dividing by ±1 gives exactly what multiplying by it gives (sign of zero included), at a
    fraction of a division's time."""
    return value * d if axis else value / d


@njit(cache=True)
def ray_entry(x, y, dx, dy, half):
    """Distance along (dx, dy) from (x, y) at which the ray enters the obstacle, or inf.

    A ray that only slides along a face or grazes a corner (never reaches the interior) does not
    enter; one that starts touching a face and points into it enters at distance 0.
    """
    inner = half - EPS
    axis = dx == 0.0 or dy == 0.0
    t0 = -np.inf
    t1 = np.inf
    if dx == 0.0:
        if x <= -inner or x >= inner:
            return np.inf
    else:
        a = _over(-inner - x, dx, axis)
        b = _over(inner - x, dx, axis)
        t0 = max(t0, min(a, b))
        t1 = min(t1, max(a, b))
    if dy == 0.0:
        if y <= -inner or y >= inner:
            return np.inf
    else:
        a = _over(-inner - y, dy, axis)
        b = _over(inner - y, dy, axis)
        t0 = max(t0, min(a, b))
        t1 = min(t1, max(a, b))
    if t1 <= max(t0, 0.0):
        return np.inf
    entry = 0.0
    if dx != 0.0:
        entry = max(entry, min(_over(-half - x, dx, axis), _over(half - x, dx, axis)))
    if dy != 0.0:
        entry = max(entry, min(_over(-half - y, dy, axis), _over(half - y, dy, axis)))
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


# ============================================================================= MOVE

# MOVE for the compiled kernel: its meaning (:func:`move`), written once, and the exact fast path
# of a loop whose whole body is one MOVE (:func:`straight_run`, :func:`quiet_stretch`).
#
# The state a MOVE changes travels as plain scalars, in one order everywhere ("the move state"):
# ``x, y, contact, reached, hits, pending, energy, moves, travelled, loud_moves, pr_moves,
# pr_travelled, pr_units, unit_pending``. numba keeps them in registers, which arrays or records
# would not. The functions run per MOVE are inlined (``inline="always"``) and take no array: numba
# counts a reference to an array argument of an inlined function on each call.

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
    one MOVE: run_genome runs every MOVE through here, so that the code of :func:`move` is
    compiled once (numba inlines these functions; an array argument would cost a reference
    count per call, hence none).

    Exact: it runs what the interpreter runs, command for command. Each MOVE is :func:`move`;
    each end of the body is the loop's end (one repetition fewer, no step) followed by the next
    MOVE's step. It stops where the interpreter would do anything else: after the loop's last
    MOVE (``left`` 1: run_genome's segment end then leaves the loop), when the budget is spent
    (run_genome's budget test ends the trial), or after a MOVE in the main program
    (``interruptible``) that left an enabled interrupt pending (run_genome serves it; within a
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
            break  # run_genome serves it after this MOVE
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


# ============================================================================= repeated passes

# Repeated passes for the compiled kernel: the exact fast path at a loop's end.
#
# When a pass of a loop ends in the state it began in, every further pass may repeat it exactly;
# run_genome then adds those that fit whole in the step budget at once instead of running their
# commands (its loop's end says when and why that is exact). The state at the start of a pass is kept in a row of
# ``pass_int`` / ``pass_float`` (one row per loop on the stack), indexed by ``P_*``;
# :func:`energy_sums_exact` says when this is allowed.

# The state at the start of a loop's pass (run_genome's pass_int / pass_float).
(P_STEPS, P_HEADING, P_ENABLED, P_PENDING, P_READINGS, P_NOISY, P_TURNS, P_HITS, P_LOUD_MOVES, P_MOVES,
 P_PR_MOVES, P_MONITORS, P_INT_COUNT) = range(13)
(P_X, P_Y, P_TRAVELLED, P_PR_TRAVELLED, P_PR_UNITS, P_ENERGY, P_MONITOR_ENERGY, P_LAST_READING, P_UNIT_PENDING,
 P_FLOAT_COUNT) = range(10)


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


@njit(cache=True, inline="always")
def misses_ahead(x, y, heading, half):
    """Whether the range sensor's ray from (x, y) along ``heading`` misses the obstacle, from here
    and from every point further along the ray: the obstacle lies wholly behind it on an axis the
    heading moves along, or wholly beside it on an axis it does not.

    Each case is a test of ray_entry that returns inf, and stays true as the robot steps along
    the heading (x + dx·step never decreases for dx > 0, never increases for dx < 0, and is x for
    dx = 0), so a reading from any such point is exactly the sensor's range.
    """
    inner = half - EPS
    dx = HEADING_DX[heading]
    dy = HEADING_DY[heading]
    if (dx > 0.0 and x >= inner) or (dx < 0.0 and x <= -inner) or (dx == 0.0 and (x <= -inner or x >= inner)):
        return True
    return (dy > 0.0 and y >= inner) or (dy < 0.0 and y <= -inner) or (dy == 0.0 and (y <= -inner or y >= inner))


@njit(cache=True, inline="always")
def save_pass(pass_int, pass_float, slot, steps, heading, enabled, pending, readings, noisy, turns, hits, loud_moves,
              moves, pr_moves, monitors, x, y, travelled, pr_travelled, pr_units, energy, monitor_energy,
              last_reading, unit_pending):
    """Keep the state at the start of a loop's pass in row ``slot`` of pass_int / pass_float."""
    pass_int[slot, P_STEPS] = steps
    pass_int[slot, P_HEADING] = heading
    pass_int[slot, P_ENABLED] = enabled
    pass_int[slot, P_PENDING] = pending
    pass_int[slot, P_READINGS] = readings
    pass_int[slot, P_NOISY] = noisy
    pass_int[slot, P_TURNS] = turns
    pass_int[slot, P_HITS] = hits
    pass_int[slot, P_LOUD_MOVES] = loud_moves
    pass_int[slot, P_MOVES] = moves
    pass_int[slot, P_PR_MOVES] = pr_moves
    pass_int[slot, P_MONITORS] = monitors
    pass_float[slot, P_X] = x
    pass_float[slot, P_Y] = y
    pass_float[slot, P_TRAVELLED] = travelled
    pass_float[slot, P_PR_TRAVELLED] = pr_travelled
    pass_float[slot, P_PR_UNITS] = pr_units
    pass_float[slot, P_ENERGY] = energy
    pass_float[slot, P_MONITOR_ENERGY] = monitor_energy
    pass_float[slot, P_LAST_READING] = last_reading
    pass_float[slot, P_UNIT_PENDING] = unit_pending


@njit(cache=True, inline="always")
def quiet_passes(whole, x, y, travelled, pr_travelled, heading, pass_moves, pass_pr_moves, motion):
    """Of the ``whole`` further passes of a loop whose last pass moved only by ``pass_moves``
    quiet MOVEs (``pass_pr_moves`` of them in a PR loop) and repeats its state otherwise: how many
    repeat it exactly, and the position and distances after them.

    The next pass does the same as long as each of its MOVEs starts quiet too (beyond
    quiet_limit: it goes its full length in the one heading the pass keeps, and touches
    nothing), which is checked move by move; the position and the distances are added in the
    same order the commands would add them.
    """
    step_length = motion[0]
    quiet_limit = motion[2]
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


# ============================================================================= the interpreter


@njit(cache=True)
def trial_fitness(final_distance, energy, hits, kp):
    """base + closeness·exp(−d/scale) − energy − penalty·hits."""
    return (
        kp[K_BASE]
        + kp[K_CLOSENESS] * math.exp(-final_distance / kp[K_SCALE])
        - energy
        - kp[K_HIT_PENALTY] * hits
    )


@njit(cache=True, inline="always")
def eva_value(n, reached, contact, goal_direction, last_reading):
    """EVA n: 0 reached (1 or 0), 1 contact (1 or 0), 2 the goal's direction, 3 the last reading
    (0 before the first)."""
    if n == EVA_REACHED:
        return 1.0 if reached else 0.0
    if n == EVA_CONTACT:
        return 1.0 if contact else 0.0
    if n == EVA_GOAL_DIRECTION:
        return float(goal_direction)
    return last_reading


@njit(cache=True, inline="always")
def traced_value(op, a, loop_cap, reached, contact, goal_direction, last_reading):
    """What a trace shows of a command just run, from the state after it: a reading (EVA 3 holds
    it: the last reading, new or equal), an EVA's value (MONITOR of another EVA, IF), a loop's
    count (a LOOP changes no EVA, so its count is read again); NaN for the others."""
    if op == MONITOR or op == IF_STOP:
        return eva_value(a, reached, contact, goal_direction, last_reading)
    if op == LOOP_TIMES:
        return float(a)
    if op == LOOP_EVA:
        count = int(math.floor(max(0.0, eva_value(a, reached, contact, goal_direction, last_reading)) + EPS))
        return float(min(count, loop_cap))
    return np.nan


@njit(cache=True)
def record(traces, t, events, steps, segment, pc, op, a, loop_cap, reached, contact, goal_direction, last_reading,
           x, y, heading, energy, hits):
    """Row ``events`` of trial t's trace: the command just run and the state after it (if the
    trace has room); returns the event count. Not inlined: only a trace calls it, and the
    interpreter's loop runs faster without its stores (at the price of a call per event)."""
    if events < traces.shape[1]:
        traces[t, events, T_STEP] = steps
        traces[t, events, T_SEGMENT] = segment
        traces[t, events, T_PC] = pc
        traces[t, events, T_OP] = op
        traces[t, events, T_VALUE] = traced_value(op, a, loop_cap, reached, contact, goal_direction, last_reading)
        traces[t, events, T_X] = x
        traces[t, events, T_Y] = y
        traces[t, events, T_HEADING] = heading
        traces[t, events, T_ENERGY] = energy
        traces[t, events, T_HITS] = hits
    return events + 1


@njit(cache=True)
def scratch_arrays(width):
    """Working arrays of run_genome for genomes of ``width`` commands (+1), reused from genome to
    genome: their stale contents are never read (each trial and loop entry starts them afresh).
    One loop stack serves the main program and the running handler: a handler's loops sit above
    the main program's, which wait for its return (segments are disjoint, so the two together
    hold at most one loop per command)."""
    return (
        np.zeros(width, dtype=np.int64),  # loop stack: header position
        np.zeros(width, dtype=np.int64),  # passes left
        np.zeros(width, dtype=np.bool_),  # a PR loop
        np.zeros((width, P_INT_COUNT), dtype=np.int64),  # the state at a pass's start
        np.zeros((width, P_FLOAT_COUNT)),
    )


@njit(cache=True)
def run_genome(g, program, world, kp, exact_energy, measures, traces, event_counts, scratch):
    """Run genome ``g`` on every trial; write each trial's measures into ``measures[g, t]``;
    return its mean fitness.

    ``program`` = (ops, argument, threshold, main_end, handler_start, handler_end), the decoded
    batch; ``world`` = (start_x, start_y, heading, goal_x, goal_y, goal_direction, normals), the
    trials, ``normals[t, k]`` the k-th standard normal of trial t; ``scratch`` from
    :func:`scratch_arrays`; ``exact_energy`` is :func:`energy_sums_exact` (passes may be
    skipped); ``traces[t]`` receives one row per executed command of trial t and
    ``event_counts[t]`` their number, or ``traces`` is None for no trace.

    numba compiles this twice, once without a trace (``traces`` None: every line of the trace
    is gone from the code, which makes the interpreter's loop a tenth faster) and once with one.

    One function for a genome's trials and every command, with the helpers that run per command
    inlined and given no arrays: a compiled call counts a reference to each array it is passed,
    which at a call per trial cost a fifth of the time.
    """
    ops_all, argument_all, threshold_all, main_end_all, handler_start_all, handler_end_all = program
    start_x, start_y, start_heading, goal_x_all, goal_y_all, goal_direction_all, normals = world
    stack_pos, stack_left, stack_pr, pass_int, pass_float = scratch
    ops = ops_all[g]
    argument = argument_all[g]
    threshold = threshold_all[g]
    main_end = main_end_all[g]
    handler_start = handler_start_all[g]
    handler_end = handler_end_all[g]
    half = kp[K_HALF]
    sensor_range = kp[K_RANGE]
    noise = kp[K_NOISE]
    turn_cost = kp[K_COST_TURN]
    setcourse_cost = kp[K_COST_SETCOURSE]
    monitor_cost = kp[K_COST_MONITOR]
    budget = int(kp[K_BUDGET])
    loop_cap = int(kp[K_LOOP_CAP])
    tracing = traces is not None  # a constant of each compiled version
    total = 0.0

    for t in range(start_x.shape[0]):
        goal_x = goal_x_all[t]
        goal_y = goal_y_all[t]
        goal_direction = goal_direction_all[t]
        motion = motion_constants(kp, goal_x, goal_y)
        # The robot, its EVAs (eva_value) and their interrupts.
        x = start_x[t]
        y = start_y[t]
        heading = start_heading[t]
        contact = False  # EVA 1
        reached = False  # EVA 0: in contact within the goal radius of the goal
        last_reading = 0.0  # EVA 3: nothing read yet
        enabled = 0  # bit n: interrupt of EVA n enabled
        pending = 0  # bit n: EVA n changed while enabled, handler not yet run
        # What the trial counts and spends.
        steps = 0
        readings = 0
        noisy = 0  # readings that drew noise (the others repeat from the same place)
        turns = 0  # changes of heading (repeated passes)
        monitors = 0
        hits = 0
        moves = 0
        energy = 0.0
        monitor_energy = 0.0
        travelled = 0.0
        pr_travelled = 0.0
        pr_units = 0.0
        unit_pending = 0.0  # floor of the last reading, until a PR move uses it
        pr_moves = 0  # MOVEs inside a PR loop
        loud_moves = 0  # MOVEs that began within quiet_limit of the obstacle (repeated passes)
        events = 0
        end_reason = END_OF_PROGRAM
        # Where the interpreter is. The stack holds the main program's loops, then the running
        # handler's from ``base`` on; ``pr_active`` counts the running segment's PR loops.
        in_handler = False
        running_eva = SEGMENT_MAIN
        sp = 0
        base = 0
        pr_active = 0
        main_pr_active = 0
        saved_pc = 0
        pc = 0
        seg_end = main_end

        while True:
            if pc >= seg_end:
                if sp > base:
                    # The end of a pass of the innermost loop: repeat its body, or leave the loop.
                    top = sp - 1
                    left = stack_left[top] - 1
                    if left > 0 and pass_int[top, P_STEPS] >= 0:
                        # The next passes may repeat this one exactly: skip those that fit whole
                        # in the budget. The pass is repeated exactly if it ends with the switches,
                        # pending interrupts, heading, hits and EVA 3 (the last reading) that it
                        # began with (EVA 0 and 1 follow from the position), took no reading that
                        # drew noise, and either
                        #  * it did not move: the next passes do the very same, turns, readings
                        #    and handlers included (what a pass does is a function of the state it
                        #    starts in, and a reading that draws no noise one of the position and
                        #    the heading); or
                        #  * it kept its heading throughout and moved only by quiet MOVEs
                        #    (quiet_passes), and if it took readings, it saw nothing ahead from
                        #    where it began on (misses_ahead: each reading is the sensor's range,
                        #    so EVA 3, the last of them, was the range already), so no EVA
                        #    changes and no handler runs.
                        # Readings that draw no noise change no draw of the noise stream: the
                        # passes skipped count their readings, so a later noisy reading uses the
                        # normal it would have.
                        # The units of the last reading only count PR units: a pass that read
                        # must end with those it began with (then each pass adds the same units),
                        # one that did not leaves none to the next (the first PR MOVE took them).
                        skipped = 0
                        if (heading == pass_int[top, P_HEADING] and enabled == pass_int[top, P_ENABLED]
                                and pending == pass_int[top, P_PENDING] and hits == pass_int[top, P_HITS]
                                and noisy == pass_int[top, P_NOISY]
                                and last_reading == pass_float[top, P_LAST_READING]
                                and (readings == pass_int[top, P_READINGS]
                                     or unit_pending == pass_float[top, P_UNIT_PENDING])):
                            whole = (budget - steps) // (steps - pass_int[top, P_STEPS])
                            if whole > left:
                                whole = left
                            if (x == pass_float[top, P_X] and y == pass_float[top, P_Y]
                                    and travelled == pass_float[top, P_TRAVELLED]
                                    and pr_travelled == pass_float[top, P_PR_TRAVELLED]):
                                skipped = whole
                            elif (loud_moves == pass_int[top, P_LOUD_MOVES] and turns == pass_int[top, P_TURNS]
                                  and (readings == pass_int[top, P_READINGS]
                                       or misses_ahead(pass_float[top, P_X], pass_float[top, P_Y], heading, half))):
                                skipped, x, y, travelled, pr_travelled = quiet_passes(
                                    whole, x, y, travelled, pr_travelled, heading, moves - pass_int[top, P_MOVES],
                                    pr_moves - pass_int[top, P_PR_MOVES], motion)
                        if skipped > 0:
                            # A repeated pass spends what the first did, so the counts grow by
                            # the pass's count times the passes skipped. Energy too, in one
                            # product: passes are saved only when every cost is a multiple of
                            # 2^-10 and the sums stay far below 2^43 (energy_sums_exact), so every
                            # partial sum is exact and adding the pass's spending once per pass
                            # would give the same number; the PR units are sums of integers.
                            steps += skipped * (steps - pass_int[top, P_STEPS])
                            moves += skipped * (moves - pass_int[top, P_MOVES])
                            pr_moves += skipped * (pr_moves - pass_int[top, P_PR_MOVES])
                            monitors += skipped * (monitors - pass_int[top, P_MONITORS])
                            energy += skipped * (energy - pass_float[top, P_ENERGY])
                            monitor_energy += skipped * (monitor_energy - pass_float[top, P_MONITOR_ENERGY])
                            if readings != pass_int[top, P_READINGS]:
                                readings += skipped * (readings - pass_int[top, P_READINGS])
                                pr_units += skipped * (pr_units - pass_float[top, P_PR_UNITS])
                            left -= skipped
                    if left > 0:
                        stack_left[top] = left
                        pc = stack_pos[top] + 1
                        if left >= 2 and exact_energy:
                            save_pass(pass_int, pass_float, top, steps, heading, enabled, pending, readings, noisy,
                                      turns, hits, loud_moves, moves, pr_moves, monitors, x, y, travelled,
                                      pr_travelled, pr_units, energy, monitor_energy, last_reading, unit_pending)
                        else:
                            pass_int[top, P_STEPS] = -1  # no pass to compare with
                    else:
                        if stack_pr[top]:
                            pr_active -= 1
                        sp = top
                    continue
                if not in_handler:
                    break  # the end of the program
                # A handler returns to where the main program was interrupted.
                in_handler = False
                running_eva = SEGMENT_MAIN
                pc = saved_pc
                seg_end = main_end
                sp = base
                base = 0
                pr_active = main_pr_active
            else:
                if steps >= budget:
                    end_reason = END_BUDGET
                    break
                op = ops[pc]
                here = pc
                steps += 1
                pc += 1
                if op == MOVE:
                    # MOVE (move). One that is the whole body of the innermost loop goes on with
                    # the loop's further passes as a straight run (straight_run says why that is
                    # exact); any other, and every MOVE when tracing, is a run of one (left 1).
                    straight = not tracing and pc == seg_end and sp > base and stack_pos[sp - 1] == here - 1
                    left = stack_left[sp - 1] if straight else 1
                    (left, steps, x, y, contact, reached, hits, pending, energy, moves, travelled, loud_moves,
                     pr_moves, pr_travelled, pr_units, unit_pending) = straight_run(
                        left, steps, budget, not in_handler, x, y, contact, reached, hits, pending, energy, moves,
                        travelled, loud_moves, pr_moves, pr_travelled, pr_units, unit_pending, heading, enabled,
                        pr_active > 0, motion)
                    if straight:
                        stack_left[sp - 1] = left
                    elif not tracing and not contact and (in_handler or (pending & enabled) == 0):
                        # MOVEs written out one after another (a blind approach), out of contact
                        # and with no interrupt to serve: each further one that starts quiet is
                        # run here, as the interpreter would run it — the budget's test, its
                        # step, and what quiet_stretch adds, in that order — without going round
                        # the interpreter's loop. A quiet MOVE changes no EVA and makes no
                        # interrupt pending (quiet_stretch), so neither condition changes on the
                        # way; a MOVE after a MOVE is never a loop's whole body, so never
                        # straight; the first PR MOVE of the run has taken the reading's units.
                        step_length = motion[0]
                        quiet_limit = motion[2]
                        move_cost = motion[3]
                        while (pc < seg_end and ops[pc] == MOVE and steps < budget
                               and max(abs(x), abs(y)) > quiet_limit):
                            steps += 1
                            pc += 1
                            x = x + HEADING_DX[heading] * step_length
                            y = y + HEADING_DY[heading] * step_length
                            energy += move_cost
                            moves += 1
                            travelled += step_length
                            if pr_active > 0:
                                pr_travelled += step_length
                                pr_moves += 1
                elif op == LOOP_TIMES or op == LOOP_EVA:
                    a = argument[here]
                    if op == LOOP_TIMES:
                        count = a
                    else:
                        count = int(math.floor(max(0.0, eva_value(a, reached, contact, goal_direction,
                                                                  last_reading)) + EPS))
                        if count > loop_cap:
                            count = loop_cap
                    if count == 0 or pc >= seg_end:
                        # Nothing to repeat: go straight to the end of the segment.
                        pc = seg_end
                    else:
                        # A proportional reduction loop: its count came from a reading.
                        is_pr = op == LOOP_EVA and a == EVA_OBSTACLE_AHEAD and readings > 0
                        stack_pos[sp] = here
                        stack_left[sp] = count
                        stack_pr[sp] = is_pr
                        if count >= 2 and exact_energy and not (pc + 1 == seg_end and (
                                ops[pc] == MOVE or ops[pc] == TURNLEFT or ops[pc] == TURNRIGHT)):
                            # The first pass is compared at its end (a body of one MOVE or one
                            # turn runs straight instead).
                            save_pass(pass_int, pass_float, sp, steps, heading, enabled, pending, readings,
                                      noisy, turns, hits, loud_moves, moves, pr_moves, monitors, x, y, travelled,
                                      pr_travelled, pr_units, energy, monitor_energy, last_reading, unit_pending)
                        else:
                            pass_int[sp, P_STEPS] = -1
                        sp += 1
                        if is_pr:
                            pr_active += 1
                elif op == MONITOR:
                    energy += monitor_cost
                    monitor_energy += monitor_cost
                    monitors += 1
                    a = argument[here]
                    if a == EVA_OBSTACLE_AHEAD:
                        # The range sensor (range_reading, written out to count the readings
                        # that draw noise).
                        true_distance = ray_entry(x, y, HEADING_DX[heading], HEADING_DY[heading], half)
                        if true_distance > sensor_range:
                            reading = sensor_range
                        else:
                            spread = noise * true_distance
                            if spread > 0.0:
                                if readings >= normals.shape[1]:
                                    end_reason = END_WIDER  # this reading's error is not drawn yet
                                    break
                                reading = true_distance + math.sqrt(spread) * normals[t, readings]
                                if not reading > 0.0:
                                    reading = 0.0
                                noisy += 1
                            else:
                                # No noise to draw: t + √0·(any error) is t itself (and t ≥ 0).
                                reading = true_distance
                        readings += 1
                        unit_pending = math.floor(reading + EPS)
                        if reading != last_reading:
                            last_reading = reading
                            pending |= 8 & enabled
                elif op == IF_STOP:
                    if eva_value(argument[here], reached, contact, goal_direction, last_reading) <= threshold[here] + EPS:
                        end_reason = END_STOP
                elif op == TURNLEFT or op == TURNRIGHT:
                    # A turn that is the whole body of the innermost loop turns on with the loop's
                    # further passes, as many as the budget allows, in one step: a turn changes
                    # no EVA (no interrupt), and each pass is the turn and the loop's end.
                    # Energy in one product needs sums of costs that are exact
                    # (energy_sums_exact), as for repeated passes.
                    passes = 1
                    if not tracing and pc == seg_end and sp > base and stack_pos[sp - 1] == here - 1:
                        passes = min(stack_left[sp - 1], budget - steps + 1)
                        stack_left[sp - 1] -= passes - 1  # its last pass ends at the segment's end
                        steps += passes - 1
                    heading = (heading + (passes if op == TURNLEFT else 7 * passes)) & 7
                    turns += passes
                    if exact_energy:
                        energy += passes * turn_cost
                    else:
                        for _ in range(passes):
                            energy += turn_cost
                elif op == SETCOURSEGOAL:
                    if heading != goal_direction:
                        heading = goal_direction
                        turns += 1
                    energy += setcourse_cost
                elif op == ENABLE:
                    enabled |= 1 << argument[here]
                elif op == DISABLE:
                    a = argument[here]
                    enabled &= ~(1 << a)
                    pending &= ~(1 << a)
                if traces is not None:
                    events = record(traces, t, events, steps, running_eva, here, op, argument[here], loop_cap,
                                    reached, contact, goal_direction, last_reading, x, y, heading, energy, hits)
                if end_reason != END_OF_PROGRAM:
                    break
            # After a command (or a handler's return): serve the lowest pending enabled interrupt.
            if not in_handler:
                ready = pending & enabled
                if ready != 0:
                    served = 0
                    while (ready >> served) & 1 == 0:
                        served += 1
                    pending &= ~(1 << served)
                    in_handler = True
                    running_eva = served
                    saved_pc = pc
                    pc = handler_start[served]
                    seg_end = handler_end[served]
                    base = sp
                    main_pr_active = pr_active
                    pr_active = 0

        final_distance = math.sqrt((x - goal_x) ** 2 + (y - goal_y) ** 2)
        fitness = trial_fitness(final_distance, energy, hits, kp)
        out = measures[g, t]  # one view a trial
        out[M_FITNESS] = fitness
        out[M_FINAL_DISTANCE] = final_distance
        out[M_HITS] = hits
        out[M_MONITORS] = monitors
        out[M_READINGS] = readings
        out[M_MONITOR_COST] = monitor_energy
        out[M_ENERGY] = energy
        out[M_STEPS] = steps
        out[M_MOVES] = moves
        out[M_DISTANCE] = travelled
        out[M_PR_DISTANCE] = pr_travelled
        out[M_PR_UNITS] = pr_units
        out[M_END_REASON] = end_reason
        event_counts[t] = events
        total += fitness
    return total / start_x.shape[0]


@njit(cache=True, nogil=True)
def evaluate_genomes(program, world, kp, measures, fitness, first, last):
    """Mean fitness of genomes ``first`` … ``last`` − 1 over every trial, into ``fitness``.

    Without the GIL: the evaluator runs ranges of one batch on several threads at once. Each
    genome's trials run on one thread in a fixed order and touch only that genome's rows, so
    results do not depend on the number of threads or on how the batch is split.
    """
    counts = np.zeros(world[0].shape[0], dtype=np.int64)
    scratch = scratch_arrays(program[0].shape[1] + 1)
    exact_energy = energy_sums_exact(kp)
    for g in range(first, last):
        fitness[g] = run_genome(g, program, world, kp, exact_energy, measures, None, counts, scratch)
