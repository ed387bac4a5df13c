"""The simulator: world and noise, the compiled evaluator, and traces of single programs.

``kernel`` is a public module: its ``M_*`` constants index the measure axis of
``Evaluation.measures`` (their names are ``MEASURE_NAMES``) and ``END_*`` are the end reasons.
The policy hook (``run_policy`` with a ``Policy`` that sees an ``Observation`` and returns one of
``ACTIONS``) drives the same kernel with Python code instead of a program.
"""

from . import kernel
from .evaluator import (
    END_REASONS,
    MEASURE_NAMES,
    Evaluation,
    TrialTrace,
    evaluate,
    mean_fitness,
    outcomes,
    thread_count,
    trace,
)
from .fitness import closeness, trial_fitness
from .params import (
    DEFAULT_PARAMS,
    MODELS,
    SELECTED,
    SMALL_OBSTACLE,
    STORED_BASE,
    SimParams,
    model,
)
from .policy import (
    ACTIONS,
    MONITOR,
    MOVE,
    SETCOURSEGOAL,
    STOP,
    TURNLEFT,
    TURNRIGHT,
    Observation,
    Policy,
    run_policy,
)
from .world import (
    JUDGING_STREAM,
    MAX_SEED,
    TEST_STREAM,
    TRAIN_STREAM,
    Condition,
    Pairs,
    Trials,
    check_condition,
    check_table_size,
    fixed_trials,
    generate_pairs,
    make_trials,
    max_distance,
    max_noise,
    noise_table,
    place_pairs,
)

__all__ = [
    "ACTIONS",
    "MONITOR",
    "MOVE",
    "SETCOURSEGOAL",
    "STOP",
    "TURNLEFT",
    "TURNRIGHT",
    "DEFAULT_PARAMS",
    "SELECTED",
    "MODELS",
    "SMALL_OBSTACLE",
    "STORED_BASE",
    "END_REASONS",
    "MEASURE_NAMES",
    "JUDGING_STREAM",
    "MAX_SEED",
    "TEST_STREAM",
    "TRAIN_STREAM",
    "Condition",
    "Evaluation",
    "Observation",
    "Policy",
    "Pairs",
    "SimParams",
    "TrialTrace",
    "Trials",
    "check_condition",
    "check_table_size",
    "closeness",
    "evaluate",
    "fixed_trials",
    "generate_pairs",
    "kernel",
    "make_trials",
    "max_distance",
    "max_noise",
    "mean_fitness",
    "outcomes",
    "model",
    "noise_table",
    "place_pairs",
    "run_policy",
    "thread_count",
    "trace",
    "trial_fitness",
]
