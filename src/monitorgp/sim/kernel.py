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
passes; the interpreter loop. :func:`run_trial` is the interpreter loop: each command's meaning
is in its branch, MOVE's in :func:`move`. Two exact fast paths give the same numbers as running
every command (``trace`` takes neither): a loop whose whole body is one MOVE runs as a straight
run (:func:`straight_run`, :func:`quiet_stretch`), and passes of a loop that repeat the previous
one exactly are skipped at the loop's end (:func:`skip_repeated_passes`).

Why one module of about 800 lines, not five: numba's cache (``cache=True``) notices only a change
in the file of the function it compiled, so a compiled function that calls a compiled function
of another file goes on running the old code after that file is edited, silently
(tests/test_simulator.py checks that no compiled function here calls one of another module).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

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
    "end_reason",  # END_OF_PROGRAM, END_STOP or END_BUDGET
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

# Columns of a trace event (one per executed command).
TRACE_NAMES = ("step", "segment", "pc", "op", "value", "x", "y", "heading", "energy", "hits")
T_STEP, T_SEGMENT, T_PC, T_OP, T_VALUE, T_X, T_Y, T_HEADING, T_ENERGY, T_HITS = range(len(TRACE_NAMES))
SEGMENT_MAIN = -1  # T_SEGMENT holds the EVA number of the running handler, or this

# Opcodes (mirrors monitorgp.language.Op; plain ints so numba folds them into the code).
NOP, MOVE, TURNLEFT, TURNRIGHT, SETCOURSEGOAL, MONITOR = 0, 1, 2, 3, 4, 5
LOOP_TIMES, LOOP_EVA, IF_STOP, ENABLE, DISABLE = 6, 7, 8, 9, 10


# ============================================================================= the geometry

# The world's geometry for the compiled kernel: the obstacle, one step of motion, contact, the
# goal's radius and the range sensor.
#
# numba code over scalars (compiled, or interpreted under ``NUMBA_DISABLE_JIT=1``); the kernel and
# the policy hook (:mod:`monitorgp.sim.policy`) both move the robot with these functions.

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


# ============================================================================= repeated passes

# Repeated passes for the compiled kernel: the exact fast path at a loop's end.
#
# When a pass of a loop ends in the state it began in, every further pass may repeat it exactly;
# run_trial then adds those that fit whole in the step budget at once
# (:func:`skip_repeated_passes`) instead of running their commands. The state at the start of a
# pass is kept in a row of ``pass_int`` / ``pass_float`` (:func:`save_pass`), indexed by ``P_*``;
# :func:`repeatable_suffixes` and :func:`energy_sums_exact` say where and when this is allowed.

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


@njit(cache=True)
def _record(trace, n, step, segment, pc, op, value, x, y, heading, energy, hits):
    if n < trace.shape[0]:
        row = trace[n]
        row[T_STEP] = step
        row[T_SEGMENT] = segment
        row[T_PC] = pc
        row[T_OP] = op
        row[T_VALUE] = value
        row[T_X] = x
        row[T_Y] = y
        row[T_HEADING] = heading
        row[T_ENERGY] = energy
        row[T_HITS] = hits
    return n + 1


@njit(cache=True, inline="always")
def eva_value(n, reached, contact, goal_direction, last_reading):
    """EVA n: 0 reached (1 or 0), 1 contact (1 or 0), 2 the goal's direction, 3 the last reading
    (0 before the first)."""
    if n == 0:
        return 1.0 if reached else 0.0
    if n == 1:
        return 1.0 if contact else 0.0
    if n == 2:
        return float(goal_direction)
    return last_reading


@njit(cache=True)
def run_trial(genome, trial, kp, scratch, exact_energy, out, trace):
    """Run one program on one trial; write the measures into ``out``; return the event count.

    ``genome`` = (ops, argument, threshold, main_end, handler_start, handler_end), one genome's
    decoded rows; ``trial`` = (start_x, start_y, heading, goal_x, goal_y, goal_direction,
    normals), ``normals`` the trial's row of standard normals; ``scratch`` from
    :func:`_scratch`, holding :func:`repeatable_suffixes` of the genome; ``exact_energy`` is
    :func:`energy_sums_exact` (passes may be skipped); ``trace`` receives one row per executed
    command (pass a 0-row array for no trace).
    """
    ops, argument, threshold, main_end, handler_start, handler_end = genome
    start_x, start_y, heading, goal_x, goal_y, goal_direction, normals = trial
    stack_pos, stack_left, stack_pr, pass_int, pass_float, repeatable_from = scratch
    motion = motion_constants(kp, goal_x, goal_y)
    step_length, half, quiet_limit = motion[0], motion[1], motion[2]
    noise = kp[K_NOISE]
    budget = int(kp[K_BUDGET])
    loop_cap = int(kp[K_LOOP_CAP])
    tracing = trace.shape[0] > 0

    # The robot, its EVAs (eva_value) and their interrupts.
    x = start_x
    y = start_y
    contact = False  # EVA 1
    reached = False  # EVA 0: in contact within the goal radius of the goal
    last_reading = 0.0  # EVA 3: nothing read yet
    enabled = 0  # bit n: interrupt of EVA n enabled
    pending = 0  # bit n: EVA n changed while enabled, handler not yet run
    # What the trial counts and spends.
    steps = 0
    readings = 0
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
    # Where the interpreter is.
    ctx = 0  # 0: main program, 1: a handler
    running_eva = SEGMENT_MAIN
    sp0 = 0  # loop stack depth of the main program
    sp1 = 0  # loop stack depth of the running handler
    pr_active0 = 0  # loops on the main stack that are proportional reduction loops
    pr_active1 = 0
    saved_pc = 0
    pc = 0
    seg_end = main_end

    while True:
        if pc >= seg_end:
            sp = sp0 if ctx == 0 else sp1
            if sp > 0:
                # The end of a pass of the innermost loop: repeat its body, or leave the loop.
                top = sp - 1
                left = stack_left[ctx, top] - 1
                if left > 0 and pass_int[ctx, top, P_STEPS] >= 0:
                    # The next passes may repeat this one exactly: skip those that fit whole in
                    # the budget (skip_repeated_passes says when and why that is exact).
                    (left, steps, moves, pr_moves, monitors, x, y, travelled, pr_travelled, energy,
                     monitor_energy) = skip_repeated_passes(
                        pass_int[ctx, top], pass_float[ctx, top], left, budget, step_length, quiet_limit, steps,
                        heading, enabled, pending, readings, hits, loud_moves, moves, pr_moves, monitors, x, y,
                        travelled, pr_travelled, pr_units, energy, monitor_energy)
                if left > 0:
                    stack_left[ctx, top] = left
                    pc = stack_pos[ctx, top] + 1
                    if left >= 2 and exact_energy and repeatable_from[pc]:
                        save_pass(pass_int[ctx, top], pass_float[ctx, top], steps, heading, enabled, pending,
                                  readings, hits, loud_moves, moves, pr_moves, monitors, x, y, travelled,
                                  pr_travelled, pr_units, energy, monitor_energy)
                    else:
                        pass_int[ctx, top, P_STEPS] = -1  # no pass to compare with
                else:
                    if stack_pr[ctx, top]:
                        if ctx == 0:
                            pr_active0 -= 1
                        else:
                            pr_active1 -= 1
                    if ctx == 0:
                        sp0 = top
                    else:
                        sp1 = top
                continue
            if ctx == 0:
                break  # the end of the program
            # A handler returns to where the main program was interrupted.
            ctx = 0
            running_eva = SEGMENT_MAIN
            pc = saved_pc
            seg_end = main_end
        else:
            if steps >= budget:
                end_reason = END_BUDGET
                break
            op = ops[pc]
            a = argument[pc]
            steps += 1
            value = np.nan
            here = pc
            pc += 1
            if op == MOVE:
                # MOVE (move). One that is the whole body of the innermost loop goes on with
                # the loop's further passes as a straight run (straight_run says why that is
                # exact); any other, and every MOVE when tracing, is a run of one (left 1).
                sp = sp0 if ctx == 0 else sp1
                straight = not tracing and pc == seg_end and sp > 0 and stack_pos[ctx, sp - 1] == here - 1
                left = stack_left[ctx, sp - 1] if straight else 1
                in_pr = (pr_active0 if ctx == 0 else pr_active1) > 0
                (left, steps, x, y, contact, reached, hits, pending, energy, moves, travelled, loud_moves,
                 pr_moves, pr_travelled, pr_units, unit_pending) = straight_run(
                    left, steps, budget, ctx == 0, x, y, contact, reached, hits, pending, energy, moves,
                    travelled, loud_moves, pr_moves, pr_travelled, pr_units, unit_pending, heading, enabled,
                    in_pr, motion)
                if straight:
                    stack_left[ctx, sp - 1] = left
            elif op == TURNLEFT:
                heading = (heading + 1) % 8
                energy += kp[K_COST_TURN]
            elif op == TURNRIGHT:
                heading = (heading + 7) % 8
                energy += kp[K_COST_TURN]
            elif op == SETCOURSEGOAL:
                heading = goal_direction
                energy += kp[K_COST_SETCOURSE]
            elif op == MONITOR:
                energy += kp[K_COST_MONITOR]
                monitor_energy += kp[K_COST_MONITOR]
                monitors += 1
                if a == 3:
                    reading = range_reading(x, y, heading, half, kp[K_RANGE], noise, normals[readings])
                    readings += 1
                    unit_pending = math.floor(reading + EPS)
                    value = reading
                    if reading != last_reading:
                        last_reading = reading
                        pending |= 8 & enabled
                else:
                    value = eva_value(a, reached, contact, goal_direction, last_reading)
            elif op == LOOP_TIMES or op == LOOP_EVA:
                if op == LOOP_TIMES:
                    count = a
                else:
                    count = int(math.floor(max(0.0, eva_value(a, reached, contact, goal_direction, last_reading))
                                           + EPS))
                    if count > loop_cap:
                        count = loop_cap
                value = float(count)
                if count == 0 or pc >= seg_end:
                    # Nothing to repeat: go straight to the end of the segment.
                    pc = seg_end
                else:
                    # A proportional reduction loop: its count came from a reading.
                    is_pr = op == LOOP_EVA and a == 3 and readings > 0
                    sp = sp0 if ctx == 0 else sp1
                    stack_pos[ctx, sp] = here
                    stack_left[ctx, sp] = count
                    stack_pr[ctx, sp] = is_pr
                    pass_int[ctx, sp, P_STEPS] = -1  # passes are compared from the second on
                    if ctx == 0:
                        sp0 = sp + 1
                        if is_pr:
                            pr_active0 += 1
                    else:
                        sp1 = sp + 1
                        if is_pr:
                            pr_active1 += 1
            elif op == IF_STOP:
                value = eva_value(a, reached, contact, goal_direction, last_reading)
                if value <= threshold[here] + EPS:
                    end_reason = END_STOP
            elif op == ENABLE:
                enabled |= 1 << a
            elif op == DISABLE:
                enabled &= ~(1 << a)
                pending &= ~(1 << a)
            if tracing:
                events = _record(
                    trace, events, steps, running_eva, here, op, value, x, y, heading, energy, hits
                )
            if end_reason == END_STOP:
                break
        # After a command (or a handler's return): serve the lowest pending enabled interrupt.
        if ctx == 0:
            ready = pending & enabled
            if ready != 0:
                served = 0
                while (ready >> served) & 1 == 0:
                    served += 1
                pending &= ~(1 << served)
                ctx = 1
                running_eva = served
                saved_pc = pc
                pc = handler_start[served]
                seg_end = handler_end[served]
                sp1 = 0
                pr_active1 = 0

    final_distance = math.sqrt((x - goal_x) ** 2 + (y - goal_y) ** 2)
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
    out[M_FITNESS] = trial_fitness(final_distance, energy, hits, kp)
    return events


@njit(cache=True)
def _scratch(width):
    """Working arrays of run_trial for genomes of ``width`` commands (+1), reused from genome to
    genome: their stale contents are never read (each trial and loop entry starts them afresh)."""
    return (
        np.zeros((2, width), dtype=np.int64),  # loop stacks (main, handler): header position
        np.zeros((2, width), dtype=np.int64),  # passes left
        np.zeros((2, width), dtype=np.bool_),  # a PR loop
        np.zeros((2, width, P_INT_COUNT), dtype=np.int64),  # the state at a pass's start
        np.zeros((2, width, P_FLOAT_COUNT)),
        np.zeros(width, dtype=np.bool_),  # repeatable_suffixes of the genome
    )


@njit(cache=True)
def _run_genome(g, program, world, kp, measures, traces, event_counts, scratch):
    """All trials of genome ``g``; returns its mean fitness.

    ``program`` = (ops, argument, threshold, main_end, handler_start, handler_end), the decoded
    batch; ``world`` = (start_x, start_y, heading, goal_x, goal_y, goal_direction, normals);
    ``scratch`` from :func:`_scratch`.
    """
    ops, argument, threshold, main_end, handler_start, handler_end = program
    start_x, start_y, heading, goal_x, goal_y, goal_direction, normals = world
    genome = (ops[g], argument[g], threshold[g], main_end[g], handler_start[g], handler_end[g])
    repeatable_suffixes(ops[g], argument[g], main_end[g], handler_start[g], handler_end[g], scratch[5])
    exact_energy = energy_sums_exact(kp) and traces.shape[1] == 0  # a trace records every command
    total = 0.0
    for t in range(start_x.shape[0]):
        trial = (start_x[t], start_y[t], heading[t], goal_x[t], goal_y[t], goal_direction[t], normals[t])
        event_counts[t] = run_trial(genome, trial, kp, scratch, exact_energy, measures[g, t], traces[t])
        total += measures[g, t, M_FITNESS]
    return total / start_x.shape[0]


#: Genomes per task of evaluate_batch: enough to spread the working arrays' cost, few enough to
#: balance the threads.
CHUNK = 16


@njit(cache=True, parallel=True)
def evaluate_batch(program, world, kp, measures):
    """Mean fitness of every genome over every trial, in parallel over chunks of genomes.

    Each genome's trials run on one thread in a fixed order and touch only that genome's rows,
    so results do not depend on the number of threads.
    """
    n = program[0].shape[0]
    trials = world[0].shape[0]
    width = program[0].shape[1] + 1
    fitness = np.empty(n)
    no_trace = np.zeros((trials, 0, len(TRACE_NAMES)))
    for chunk in prange((n + CHUNK - 1) // CHUNK):
        counts = np.zeros(trials, dtype=np.int64)
        scratch = _scratch(width)
        for g in range(chunk * CHUNK, min(n, (chunk + 1) * CHUNK)):
            fitness[g] = _run_genome(g, program, world, kp, measures, no_trace, counts, scratch)
    return fitness


@njit(cache=True)
def trace_genome(program, world, kp, measures, traces, event_counts):
    """Like :func:`evaluate_batch` for genome 0 only, recording every executed command."""
    return _run_genome(0, program, world, kp, measures, traces, event_counts, _scratch(program[0].shape[1] + 1))
