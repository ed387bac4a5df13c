"""Does a search setting reach the best known strategy? Shares of each cell's margin (issue 15).

Runs a grid (the paper's by default, or any noise levels and distance ranges: the settings must
work outside the paper's cells too) with the given GA overrides into a resumable store, computes
the cells' yardsticks beside the runs (cached in the store per condition and model), and prints
one JSON object: per cell the best run's and the median run's share of the margin (best tuned
baseline − doing nothing), the train − test gap of the winner, and how many cells meet the
success criterion (monitorgp.analysis.margin).

    python benchmarks/search.py --name calibrated --seeds 4
    python benchmarks/search.py --name islands --set islands=4 --noise 0.5,2 --distances 3-7,10-14
"""

from __future__ import annotations

import json
import time

from calibrate import grid_arguments
from monitorgp.analysis.margin import cell_margins, verdict
from monitorgp.experiment import Store, make_executor, run_experiment
from monitorgp.yardsticks import study


def main() -> None:
    args, experiment = grid_arguments(__doc__.splitlines()[0], 4, "search.db", "0.0,0.2,1.0,3.0,5.0")
    executor = make_executor(args.workers)
    started = time.perf_counter()
    with Store.open(args.db) as store:
        try:
            experiment_id = run_experiment(store, experiment, executor, side_tasks=study.side_tasks(store, experiment))
            study.compute(store, experiment_id, experiment, executor)
        finally:
            executor.close()
        seconds = time.perf_counter() - started
        margins = cell_margins(store, experiment_id, experiment)
        generations = [r.generations for _, _, r in store.experiment_runs(experiment_id)]
    print(json.dumps({
        "setting": args.name, "overrides": args.sets, "seeds": args.seeds,
        "wall_seconds": round(seconds, 1), "mean_generations": round(sum(generations) / len(generations), 1),
        "verdict": verdict(margins), "cells": [m.row() for m in margins],
    }, indent=1))


if __name__ == "__main__":
    main()
