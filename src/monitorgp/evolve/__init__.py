"""The genetic algorithm: parameter set, variation operators, the scoring seam, the generation loop
and its state."""

from .loop import RunResult, evolve, initial_state, next_generation, stop_reason
from .operators import warm_up
from .params import (
    CALIBRATED,
    CALIBRATED_V1,
    CONFIRMED,
    DEFAULT_GA,
    DEFAULT_SETTING,
    GA_SETTINGS,
    PAPER_LITERAL,
    RACED,
    RACED_DUP,
    REMOVED_LEVERS,
    RESAMPLED,
    RESAMPLED_RACED,
    SETTING_MEANINGS,
    SETTING_NAMES,
    STORED_BASE,
    GAParams,
    build_params,
    settings_markdown,
    stored_params,
    values_in_settings,
    without_removed_levers,
)
from .scoring import Scorer
from .state import LOG_FIELDS, GAState, LogRow

__all__ = [
    "LOG_FIELDS",
    "CALIBRATED",
    "CALIBRATED_V1",
    "CONFIRMED",
    "DEFAULT_GA",
    "DEFAULT_SETTING",
    "GA_SETTINGS",
    "PAPER_LITERAL",
    "RACED",
    "RACED_DUP",
    "REMOVED_LEVERS",
    "RESAMPLED",
    "RESAMPLED_RACED",
    "SETTING_MEANINGS",
    "SETTING_NAMES",
    "STORED_BASE",
    "GAParams",
    "GAState",
    "LogRow",
    "RunResult",
    "Scorer",
    "build_params",
    "evolve",
    "initial_state",
    "next_generation",
    "settings_markdown",
    "stop_reason",
    "stored_params",
    "values_in_settings",
    "warm_up",
    "without_removed_levers",
]
