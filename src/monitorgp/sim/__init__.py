"""The simulator: world and noise, the compiled evaluator, and traces of single programs."""

from .evaluator import (
    END_REASONS,
    MEASURE_NAMES,
    Evaluation,
    TrialTrace,
    evaluate,
    thread_count,
    trace,
)
from .params import (
    DEFAULT_PARAMS,
    MODELS,
    SELECTED,
    SMALL_OBSTACLE,
    STORED_BASE,
    SimParams,
    model,
)
from .world import (
    TEST_STREAM,
    TRAIN_STREAM,
    Condition,
    Pairs,
    Trials,
    fixed_trials,
    generate_pairs,
    make_trials,
    noise_table,
    place_pairs,
)

__all__ = [
    "DEFAULT_PARAMS",
    "SELECTED",
    "MODELS",
    "SMALL_OBSTACLE",
    "STORED_BASE",
    "END_REASONS",
    "MEASURE_NAMES",
    "TEST_STREAM",
    "TRAIN_STREAM",
    "Condition",
    "Evaluation",
    "Pairs",
    "SimParams",
    "TrialTrace",
    "Trials",
    "evaluate",
    "fixed_trials",
    "generate_pairs",
    "make_trials",
    "model",
    "noise_table",
    "place_pairs",
    "thread_count",
    "trace",
]
