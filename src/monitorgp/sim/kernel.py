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

:func:`run_trial` is the interpreter loop: each command's meaning is in its branch, MOVE's in
:func:`monitorgp.sim.moves.move`. Two exact fast paths, which give the same numbers as running
every command (``trace`` takes neither): a loop whose whole body is one MOVE runs as a straight
run (:mod:`monitorgp.sim.moves`), and passes of a loop that repeat the previous one exactly are
skipped at the loop's end (:mod:`monitorgp.sim.passes`). The geometry is in
:mod:`monitorgp.sim.geometry`, the array layouts and opcodes in :mod:`monitorgp.sim.layout`;
this module re-exports their names.

numba's cache (``cache=True``) checks only the file of the function it compiled: after editing
geometry.py, moves.py, passes.py, layout.py or world.py, delete this folder's ``__pycache__``
(or touch this file), or the functions here go on running the old code.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .geometry import EPS, move_point, near_goal, range_reading, ray_entry, touching  # noqa: F401
from .layout import (  # noqa: F401
    DISABLE,
    ENABLE,
    END_BUDGET,
    END_OF_PROGRAM,
    END_STOP,
    IF_STOP,
    K_BASE,
    K_BUDGET,
    K_CLOSENESS,
    K_COST_MONITOR,
    K_COST_MOVE,
    K_COST_SETCOURSE,
    K_COST_TURN,
    K_GOAL_RADIUS,
    K_HALF,
    K_HIT_PENALTY,
    K_LOOP_CAP,
    K_NOISE,
    K_RANGE,
    K_SCALE,
    K_STEP,
    LOOP_EVA,
    LOOP_TIMES,
    M_DISTANCE,
    M_END_REASON,
    M_ENERGY,
    M_FINAL_DISTANCE,
    M_FITNESS,
    M_HITS,
    M_MONITOR_COST,
    M_MONITORS,
    M_MOVES,
    M_PR_DISTANCE,
    M_PR_UNITS,
    M_READINGS,
    M_STEPS,
    MEASURE_NAMES,
    MONITOR,
    MOVE,
    NOP,
    SEGMENT_MAIN,
    SETCOURSEGOAL,
    T_ENERGY,
    T_HEADING,
    T_HITS,
    T_OP,
    T_PC,
    T_SEGMENT,
    T_STEP,
    T_VALUE,
    T_X,
    T_Y,
    TRACE_NAMES,
    TURNLEFT,
    TURNRIGHT,
)
from .moves import motion_constants, move, straight_run  # noqa: F401
from .passes import (  # noqa: F401
    P_FLOAT_COUNT,
    P_INT_COUNT,
    P_STEPS,
    can_repeat,
    energy_sums_exact,
    repeatable_suffixes,
    repeated_passes,
    save_pass,
    skip_repeated_passes,
)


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
                # MOVE (moves.move). One that is the whole body of the innermost loop goes on with
                # the loop's further passes as a straight run (moves.straight_run says why that is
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
