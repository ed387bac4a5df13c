"""Export a store's tables as CSV or Parquet: runs, logbooks, retests, and per-cell summaries."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from ..evolve import LOG_FIELDS
from ..experiment import RETEST_FIELDS, Store, stored_experiment
from ..studies import summarize, summary_rows


def tables(store: Store) -> dict[str, pd.DataFrame]:
    """The store as data frames, with each run's experiment, cell and replicate."""
    membership: dict[int, list[dict]] = {}
    cells = []
    for entry in store.experiments():
        design = stored_experiment(store, entry)
        for cell, replicate, record in store.experiment_runs(entry["id"]):
            membership.setdefault(record.id, []).append(
                {"experiment": design.name, "cell": cell, "replicate": replicate})
        for row in summary_rows(summarize(store, entry["id"], design)):
            cells.append({"experiment": design.name, **row})
    runs = []
    for record in store.runs():
        definition = record.definition
        base = {
            "run_id": record.id, "noise": definition["condition"]["noise"],
            "distance_lo": definition["condition"]["distance"][0],
            "distance_hi": definition["condition"]["distance"][1],
            "seed": definition["seed"], "test_seed": definition["test_seed"], "status": record.status,
            "generations": record.generations, "stop_reason": record.stop_reason,
            "evaluations": record.evaluations, "trials": record.trials, "commands": record.commands,
            "train_fitness": record.best_fitness,
            "reported_fitness": record.reported_fitness, "test_fitness": record.test_fitness, "best_program": record.best_program,
        }
        for place in membership.get(record.id, [{"experiment": None, "cell": None, "replicate": None}]):
            runs.append({**place, **base})
    runs_frame = pd.DataFrame(runs, columns=["experiment", "cell", "replicate", "run_id", "noise", "distance_lo",
                                             "distance_hi", "seed", "test_seed", "status", "generations",
                                             "stop_reason", "evaluations", "trials", "commands", "train_fitness",
                                             "reported_fitness", "test_fitness", "best_program"])
    # Counts stay integers where a run not yet started has none (pandas would make the column float).
    counts = ["cell", "replicate", "generations", "evaluations", "trials", "commands"]
    runs_frame[counts] = runs_frame[counts].astype("Int64")
    logbook = store.conn.execute(f"SELECT run_id, {', '.join(LOG_FIELDS)} FROM logbook ORDER BY run_id, generation")
    retests = store.conn.execute(f"SELECT run_id, trial, {', '.join(RETEST_FIELDS)} FROM retests ORDER BY run_id, trial")
    return {
        "runs": runs_frame,
        "logbooks": pd.DataFrame(logbook.fetchall(), columns=["run_id", *LOG_FIELDS]),
        "retests": pd.DataFrame(retests.fetchall(), columns=["run_id", "trial", *RETEST_FIELDS]),
        "cells": pd.DataFrame(cells),
    }


def export_tables(store: Store, out: Path, fmt: str) -> list[tuple[Path, int]]:
    """Write every table to ``out`` (created if needed); returns (file, rows) written."""
    frames = tables(store)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, frame in frames.items():
        path = out / f"{name}.{fmt}"
        if fmt == "csv":
            frame.to_csv(path, index=False)
        else:
            frame.to_parquet(path, index=False)
        written.append((path, len(frame)))
    return written
