"""Throughput of the experiment runner: runs per minute with 1 and 2 local workers.

Workload: a 2 × 2 grid × 4 seeds (16 runs) with the paper's GA at population 400 and at most
200 generations, w ∈ {0.2, 1.0}, distance ranges 2–10 and 15–18. Each configuration starts from
an empty store (process start-up and numba cache loading included, as a user would see them).

    python benchmarks/bench_experiment.py [--workers 1 2] [--paper]

``--paper`` also runs the whole ``paper`` preset with all cores and reports its wall time.
Prints one JSON object; ``parallel_efficiency`` = (runs/min with N workers) / (N × runs/min with 1).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from monitorgp.experiment import Store, load_preset, make_executor, parse_experiment, run_experiment

WORKLOAD = """
[experiment]
name = "bench"
noise = [0.2, 1.0]
distances = ["2-10", "15-18"]
seeds = 4
[ga]
population = 400
max_generations = 200
"""


def timed(experiment, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        executor = make_executor(workers)
        try:
            with Store.open(Path(folder) / "bench.db") as store:
                run_experiment(store, experiment, executor)
                generations = sum(r.generations for r in store.runs())
        finally:
            executor.close()
        seconds = time.perf_counter() - start
    runs = len(experiment.runs())
    return {"workers": workers, "runs": runs, "seconds": round(seconds, 2),
            "runs_per_minute": round(60 * runs / seconds, 2), "generations": generations}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--paper", action="store_true", help="also time the whole paper preset")
    args = parser.parse_args()
    experiment = parse_experiment(WORKLOAD, "bench", "bench")
    results = [timed(experiment, n) for n in args.workers]
    base = results[0]["runs_per_minute"] / results[0]["workers"]
    for r in results:
        r["parallel_efficiency"] = round(r["runs_per_minute"] / (r["workers"] * base), 3)
    out = {"benchmark": "experiment", "workload": "2 x 2 cells x 4 seeds, population 400, <= 200 generations",
           "results": results}
    if args.paper:
        paper = timed(load_preset("paper"), max(args.workers))
        out["paper_preset"] = {**paper, "minutes": round(paper["seconds"] / 60, 2)}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
