"""The compiled interpreter: the one implementation of the model's semantics.

Everything here is plain numba-compatible Python over numpy arrays, so the same code runs
compiled (the default) and interpreted under ``NUMBA_DISABLE_JIT=1`` (tests, coverage,
debugging). Callers use :mod:`monitorgp.sim.evaluate`, which prepares the arrays. The geometry
is in :mod:`monitorgp.sim.geometry`, the array layouts and opcodes in :mod:`monitorgp.sim.layout`;
this module re-exports their names.

Execution model (docs/model.md has the full story):

* a segment (main program or handler) is a half-open range of commands; a LOOP's body runs from
  the next command to the end of its segment, so nested loops are nested suffixes;
* each executed command costs one step of the budget; a LOOP header costs one step per entry,
  repeating its body costs nothing;
* after each command, a pending interrupt of an enabled EVA runs its handler (lowest EVA
  first); handlers do not interrupt each other, changes during a handler are served after it.

numba's cache (``cache=True``) checks only the file of the function it compiled: after editing
geometry.py, layout.py or world.py, delete this folder's ``__pycache__`` (or touch this file), or
the functions here go on running the old code.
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
from .world import HEADING_DX, HEADING_DY

# The state at the start of a loop's pass (run_trial's pass_int / pass_float).
(P_STEPS, P_HEADING, P_ENABLED, P_PENDING, P_READINGS, P_HITS, P_LOUD_MOVES, P_MOVES, P_PR_MOVES, P_MONITORS,
 P_INT_COUNT) = range(11)
P_X, P_Y, P_TRAVELLED, P_PR_TRAVELLED, P_PR_UNITS, P_ENERGY, P_MONITOR_ENERGY, P_FLOAT_COUNT = range(8)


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


@njit(cache=True)
def run_trial(
    ops,
    argument,
    threshold,
    main_end,
    handler_start,
    handler_end,
    start_x,
    start_y,
    heading,
    goal_x,
    goal_y,
    goal_direction,
    normals,
    kp,
    eva,
    stack_pos,
    stack_left,
    stack_pr,
    pass_int,
    pass_float,
    repeatable_from,
    exact_energy,
    out,
    trace,
):
    """Run one program on one trial; write the measures into ``out``; return the event count.

    ``ops``/``argument``/``threshold`` are one genome's decoded rows; ``normals`` is the trial's
    row of standard normals; ``eva``, ``stack_*`` are scratch arrays reused between trials;
    ``pass_*`` hold the state at the start of each loop's pass, ``repeatable_from`` is
    :func:`repeatable_suffixes` of the genome and ``exact_energy`` :func:`energy_sums_exact`;
    ``trace`` receives one row per executed command (pass a 0-row array for no trace).
    """
    step_length = kp[K_STEP]
    half = kp[K_HALF]
    noise = kp[K_NOISE]
    budget = int(kp[K_BUDGET])
    loop_cap = int(kp[K_LOOP_CAP])
    tracing = trace.shape[0] > 0
    move_cost = kp[K_COST_MOVE]
    # Beyond this max-norm a MOVE cannot reach the obstacle: move_point's test, with a margin
    # of EPS so that the position after the move is, despite rounding, still out of contact.
    quiet_limit = half + step_length + 2 * EPS

    x = start_x
    y = start_y
    eva[0] = 0.0
    eva[1] = 0.0
    eva[2] = float(goal_direction)
    eva[3] = 0.0  # nothing read yet
    contact = False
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
    loud_moves = 0  # MOVEs that began within quiet_limit of the obstacle (repeated_passes)
    steps = 0
    events = 0
    end_reason = END_OF_PROGRAM
    enabled = 0  # bit n: interrupt of EVA n enabled
    pending = 0  # bit n: EVA n changed while enabled, handler not yet run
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
            # End of the segment: repeat the innermost loop, or leave the segment.
            sp = sp0 if ctx == 0 else sp1
            if sp > 0:
                top = sp - 1
                left = stack_left[ctx, top] - 1
                if left > 0 and pass_int[ctx, top, P_STEPS] >= 0:
                    # The pass just ended may be repeated exactly by the next ones: skip those
                    # that fit whole in the budget (repeated_passes says when and how).
                    pi = pass_int[ctx, top]
                    pf = pass_float[ctx, top]
                    skipped, x, y, travelled, pr_travelled = repeated_passes(
                        pi, pf, left, steps, budget, x, y, heading, travelled, pr_travelled, pr_units,
                        enabled, pending, readings, hits, loud_moves, moves, pr_moves, step_length, quiet_limit)
                    if skipped > 0:
                        # Spending is added at once: exact, since every cost is a multiple of
                        # 2^-10 and the sums stay far below 2^43 (energy_sums_exact).
                        steps += skipped * (steps - pi[P_STEPS])
                        moves += skipped * (moves - pi[P_MOVES])
                        pr_moves += skipped * (pr_moves - pi[P_PR_MOVES])
                        monitors += skipped * (monitors - pi[P_MONITORS])
                        energy += skipped * (energy - pf[P_ENERGY])
                        monitor_energy += skipped * (monitor_energy - pf[P_MONITOR_ENERGY])
                        left -= skipped
                if left > 0:
                    stack_left[ctx, top] = left
                    pc = stack_pos[ctx, top] + 1
                    if left >= 2 and exact_energy and repeatable_from[pc]:
                        _save_pass(pass_int[ctx, top], pass_float[ctx, top], steps, heading, enabled, pending,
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
                break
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
                # A MOVE that ends its segment right after the header of the innermost loop is a
                # straight run of MOVEs: its further repetitions run here, each exactly as the
                # interpreter would run it (the loop's count, the step budget and the same arithmetic),
                # for as long as no interrupt waits to be served. Tracing takes the plain path.
                sp = sp0 if ctx == 0 else sp1
                straight_run = (not tracing and pc == seg_end and sp > 0 and stack_pos[ctx, sp - 1] == here - 1)
                dx = HEADING_DX[heading]
                dy = HEADING_DY[heading]
                while True:
                    if max(abs(x), abs(y)) <= quiet_limit:
                        loud_moves += 1
                    x, y, moved = move_point(x, y, heading, step_length, half)
                    energy += kp[K_COST_MOVE]
                    moves += 1
                    travelled += moved
                    if (pr_active0 if ctx == 0 else pr_active1) > 0:
                        pr_travelled += moved
                        pr_moves += 1
                        pr_units += unit_pending
                        unit_pending = 0.0
                    now_contact = touching(x, y, half)
                    if now_contact and not contact:
                        hits += 1
                    if now_contact != contact:
                        contact = now_contact
                        eva[1] = 1.0 if contact else 0.0
                        pending |= 2 & enabled
                    reached = 1.0 if contact and near_goal(x, y, goal_x, goal_y, kp[K_GOAL_RADIUS]) else 0.0
                    if reached != eva[0]:
                        eva[0] = reached
                        pending |= 1 & enabled
                    if not straight_run or stack_left[ctx, sp - 1] <= 1 or steps >= budget:
                        break
                    if ctx == 0 and (pending & enabled) != 0:
                        break  # the interpreter serves it after this MOVE
                    left = stack_left[ctx, sp - 1] - 1  # the loop's end: one repetition fewer, and again
                    steps += 1
                    # A quiet stretch: out of contact and more than a step (and a margin) from the
                    # obstacle, a MOVE goes its full length, cannot touch, and changes no EVA, so no
                    # interrupt can become due: only the position and the counters advance, with the
                    # same additions in the same order as above. Near the obstacle, or in contact,
                    # the full MOVE above runs again.
                    run_over = False
                    if not contact:
                        pr_move = (pr_active0 if ctx == 0 else pr_active1) > 0
                        while max(abs(x), abs(y)) > quiet_limit:
                            x = x + dx * step_length
                            y = y + dy * step_length
                            energy += move_cost
                            moves += 1
                            travelled += step_length
                            if pr_move:
                                pr_travelled += step_length
                                pr_moves += 1
                            if left <= 1 or steps >= budget:
                                run_over = True
                                break
                            left -= 1
                            steps += 1
                    stack_left[ctx, sp - 1] = left
                    if run_over:
                        break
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
                    if reading != eva[3]:
                        eva[3] = reading
                        pending |= 8 & enabled
                else:
                    value = eva[a]
            elif op == LOOP_TIMES or op == LOOP_EVA:
                if op == LOOP_TIMES:
                    count = a
                else:
                    count = int(math.floor(max(0.0, eva[a]) + EPS))
                    if count > loop_cap:
                        count = loop_cap
                value = float(count)
                if count == 0 or pc >= seg_end:
                    # Nothing to repeat: go straight to the end of the segment.
                    pc = seg_end
                else:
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
                value = eva[a]
                if eva[a] <= threshold[here] + EPS:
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
def can_repeat(op, a):
    """Whether a command can leave the state as it found it, but for steps and spending: not a
    turn (it changes the heading) nor a range reading (it draws noise and changes EVA 3)."""
    return not (op == TURNLEFT or op == TURNRIGHT or (op == MONITOR and a == 3))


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
def repeated_passes(pi, pf, left, steps, budget, x, y, heading, travelled, pr_travelled, pr_units, enabled, pending,
                    readings, hits, loud_moves, moves, pr_moves, step_length, quiet_limit):
    """How many of a loop's ``left`` further passes repeat the pass that just ended exactly and
    fit whole in the budget; and the position and distances after them.

    ``pi``/``pf`` hold the state at the pass's start. The pass is repeated exactly if it ends
    with the switches, pending interrupts, heading, readings, hits and PR units it began with
    (the EVAs follow from those: EVA 0 and 1 from the position, EVA 3 from the readings), and
    either
      * it did not move: the next passes do the very same, or
      * it moved only by quiet MOVEs (more than a step from the obstacle, run_trial's
        quiet_limit: each goes its full length in the one heading the pass keeps, and touches
        nothing): the next pass does the same as long as each of its MOVEs starts quiet too,
        which is checked move by move; the position and the distances are added in the same
        order the commands would add them.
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


@njit(cache=True)
def _save_pass(pi, pf, steps, heading, enabled, pending, readings, hits, loud_moves, moves, pr_moves, monitors,
               x, y, travelled, pr_travelled, pr_units, energy, monitor_energy):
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
def _scratch(width):
    """Working arrays of run_trial for genomes of ``width`` commands (+1), reused from genome to
    genome: their stale contents are never read (each trial and loop entry starts them afresh)."""
    return (
        np.zeros(4),  # the EVAs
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
    eva, stack_pos, stack_left, stack_pr, pass_int, pass_float, repeatable_from = scratch
    repeatable_suffixes(ops[g], argument[g], main_end[g], handler_start[g], handler_end[g], repeatable_from)
    exact_energy = energy_sums_exact(kp) and traces.shape[1] == 0  # a trace records every command
    total = 0.0
    for t in range(start_x.shape[0]):
        event_counts[t] = run_trial(
            ops[g], argument[g], threshold[g], main_end[g], handler_start[g], handler_end[g],
            start_x[t], start_y[t], heading[t], goal_x[t], goal_y[t], goal_direction[t],
            normals[t], kp, eva, stack_pos, stack_left, stack_pr, pass_int, pass_float, repeatable_from, exact_energy,
            measures[g, t], traces[t],
        )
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
