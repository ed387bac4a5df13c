"""The genetic algorithm: parameter set, variation operators, generation loop and its state."""

from .loop import Problem, RunResult, evolve, initial_state, next_generation, stop_reason
from .params import CALIBRATED, CALIBRATED_V1, GA_SETTINGS, PAPER_LITERAL, RESAMPLED, GAParams
from .state import LOG_FIELDS, GAState, LogRow

__all__ = [
    "LOG_FIELDS",
    "CALIBRATED",
    "CALIBRATED_V1",
    "GA_SETTINGS",
    "PAPER_LITERAL",
    "RESAMPLED",
    "GAParams",
    "GAState",
    "LogRow",
    "Problem",
    "RunResult",
    "evolve",
    "initial_state",
    "next_generation",
    "stop_reason",
]
