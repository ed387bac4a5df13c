"""Calibration runs: does a GA setting make evolution find proportional reduction?

Runs the grid w ∈ {0, 0.2, 1.0} × distance ∈ {1–4, 2–10, 15–18} with the given GA (and model)
overrides, N seeds per cell, into a calibration store (resumable, one experiment per setting
name), then judges every run and cell by the success criterion of docs/calibration.md and prints
one JSON object: per cell the verdict, the seeds that succeed, the best program's strategy, and the
wall time.

    python benchmarks/calibrate.py --name calibrated [--seeds 10]
    python benchmarks/calibrate.py --name literal --ga-settings paper-literal
    python benchmarks/calibrate.py --name more-pairs --set training_pairs=100
"""

from __future__ import annotations

import argparse
import json
import time

from monitorgp.config import parse_scalar
from monitorgp.experiment import Store, make_executor, parse_experiment, run_experiment
from monitorgp.studies.calibration import judge, verdict_rows

GRID = """
[experiment]
name = "{name}"
noise = {noise}
distances = {distances}
seeds = {seeds}
seed = 2024
test_pairs = 30
ga_settings = "{ga_settings}"
"""


def experiment_text(name: str, seeds: int, sets: list[str], noise: str = "0.0,0.2,1.0",
                    distances: str = "1-4,2-10,15-18", ga_settings: str = "calibrated") -> str:
    ga, sim = [], []
    for item in sets:
        key, _, value = item.partition("=")
        value = parse_scalar(value)
        line = f"{key.removeprefix('sim.').removeprefix('ga.')} = {json.dumps(value)}"
        (sim if key.startswith("sim.") else ga).append(line)
    grid = GRID.format(name=name, seeds=seeds, noise="[" + noise + "]",
                       distances=json.dumps(distances.split(",")), ga_settings=ga_settings)
    return grid + "[ga]\n" + "\n".join(ga) + "\n[sim]\n" + "\n".join(sim) + "\n"


def grid_arguments(description: str, seeds: int, db: str, noise: str) -> tuple[argparse.Namespace, object]:
    """The command line shared by the grid benchmarks, and the experiment it names."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--name", required=True)
    parser.add_argument("--set", dest="sets", action="append", default=[])
    parser.add_argument("--seeds", type=int, default=seeds)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--db", default=db)
    parser.add_argument("--noise", default=noise, help="noise levels, comma-separated")
    parser.add_argument("--distances", default="1-4,2-10,15-18", help="distance ranges, comma-separated")
    parser.add_argument("--ga-settings", default="calibrated", help="the base: calibrated or paper-literal")
    args = parser.parse_args()
    text = experiment_text(args.name, args.seeds, args.sets, args.noise, args.distances, args.ga_settings)
    return args, parse_experiment(text, args.name, args.name)


def main() -> None:
    args, experiment = grid_arguments(__doc__.splitlines()[0], 10, "calibration.db", "0.0,0.2,1.0")

    def judged(store: Store, experiment_id: int) -> dict:
        verdicts = judge(store, experiment_id, experiment)
        return {"cells": verdict_rows(verdicts),
                "target_cells_succeeding": sum(v.success for v in verdicts
                                               if (v.condition.noise, v.condition.distance) in TARGETS)}

    print(json.dumps(run_grid(args, experiment, judged), indent=1))


def run_grid(args: argparse.Namespace, experiment, judged, with_yardsticks: bool = False) -> dict:
    """Run (or resume) the grid into ``args.db``, with the cells' yardsticks if asked (beside the
    runs), and return the common figures plus ``judged(store, experiment_id)``."""
    from monitorgp.yardsticks import study

    executor = make_executor(args.workers)
    started = time.perf_counter()
    with Store.open(args.db) as store:
        try:
            sides = study.side_tasks(store, experiment) if with_yardsticks else None
            experiment_id = run_experiment(store, experiment, executor, side_tasks=sides)
            if with_yardsticks:
                study.compute(store, experiment_id, experiment, executor)
        finally:
            executor.close()
        seconds = time.perf_counter() - started
        results = judged(store, experiment_id)
        generations = [r.generations for _, _, r in store.experiment_runs(experiment_id)]
    return {"setting": args.name, "overrides": args.sets, "seeds": args.seeds, "wall_seconds": round(seconds, 1),
            "mean_generations": round(sum(generations) / len(generations), 1), **results}

TARGETS = {(0.2, (2.0, 10.0)), (0.2, (15.0, 18.0)), (1.0, (2.0, 10.0)), (1.0, (15.0, 18.0)), (0.2, (1.0, 4.0)),
           (0.0, (1.0, 4.0))}

if __name__ == "__main__":
    main()
