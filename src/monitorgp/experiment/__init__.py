"""Experiments: grids of conditions × seeds, resumable runs, the results store, executors."""

from .design import (
    Cell,
    Experiment,
    experiment_from_definition,
    load_experiment,
    load_preset,
    parse_experiment,
    preset_names,
    resolve,
    stored_experiment,
)
from .executors import (
    DaskExecutor,
    ExecutorError,
    ExecutorLost,
    ProcessExecutor,
    SerialExecutor,
    make_executor,
)
from .runner import Progress, SideTask, run_chunk, run_experiment, tracer_warm_up
from .runs import RunSpec, advance, retest, run_stored
from .store import RETEST_FIELDS, RunRecord, Store, StoreError, definition_key, pick_best_run

__all__ = [
    "RETEST_FIELDS",
    "Cell",
    "DaskExecutor",
    "Experiment",
    "ExecutorError",
    "ExecutorLost",
    "ProcessExecutor",
    "Progress",
    "RunRecord",
    "RunSpec",
    "SerialExecutor",
    "Store",
    "StoreError",
    "advance",
    "definition_key",
    "experiment_from_definition",
    "stored_experiment",
    "load_experiment",
    "load_preset",
    "make_executor",
    "parse_experiment",
    "pick_best_run",
    "preset_names",
    "resolve",
    "retest",
    "run_chunk",
    "run_experiment",
    "SideTask",
    "tracer_warm_up",
    "run_stored",
]
