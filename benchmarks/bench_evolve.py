"""Speed of the genetic algorithm on one core, at the paper's size (population 800, 15 pairs).

Prints JSON with:
* the median wall time of one generation in paper-sized runs (copies and elites are not
  re-evaluated under fixed training noise), and of one generation that evaluates all 800
  genomes (training noise resampled every generation, so nothing can be reused);
* the wall time of whole paper-sized runs (stop after 120 stagnant generations, at most 1000)
  for a few seeds, and of a run forced to the full 1000 generations.

    python benchmarks/bench_evolve.py [--seeds 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace

import numba

from monitorgp.evolve import PAPER, evolve
from monitorgp.sim import Condition

CONDITION = Condition(0.2, (2.0, 10.0))


def timed_run(seed: int, params) -> dict:
    start = time.perf_counter()
    result = evolve(CONDITION, seed, params, threads=1)
    seconds = time.perf_counter() - start
    return {
        "seed": seed,
        "seconds": round(seconds, 3),
        "generations": result.generations,
        "stop_reason": result.stop_reason,
        "evaluations": result.state.evaluations,
        "median_generation_ms": round(1000 * statistics.median(r.seconds for r in result.logbook[1:]), 3),
        "best_fitness": round(result.best_fitness, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    numba.set_num_threads(1)
    evolve(CONDITION, 0, replace(PAPER, population=20, max_generations=2), threads=1)  # compile

    runs = [timed_run(seed, PAPER) for seed in range(1, args.seeds + 1)]
    full = timed_run(1, replace(PAPER, stagnation_limit=10_000, max_generations=1000))
    resampled = evolve(CONDITION, 1, replace(PAPER, training_noise="resample", max_generations=20), threads=1)
    print(json.dumps({
        "benchmark": "evolve",
        "condition": CONDITION.label(),
        "threads": 1,
        "population": PAPER.population,
        "training_pairs": PAPER.training_pairs,
        "median_generation_ms": statistics.median(r["median_generation_ms"] for r in runs),
        "median_full_evaluation_generation_ms": round(
            1000 * statistics.median(r.seconds for r in resampled.logbook[1:]), 3),
        "median_paper_run_seconds": statistics.median(r["seconds"] for r in runs),
        "thousand_generation_run_seconds": full["seconds"],
        "runs": runs,
        "thousand_generation_run": full,
    }, indent=2))


if __name__ == "__main__":
    main()
