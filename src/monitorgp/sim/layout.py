"""The numbers the compiled kernel shares with its callers: where each parameter, measure and
trace field sits in its array, the end reasons, and the opcodes.

Plain module-level ints: numba folds them into the compiled code as constants. They are
re-exported by :mod:`monitorgp.sim.kernel`, where callers look them up.
"""

from __future__ import annotations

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
