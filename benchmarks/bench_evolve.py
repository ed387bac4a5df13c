"""Speed of the genetic algorithm on one core, at the paper's size (population 800, 15 pairs).

The paper-literal GA is timed (at the paper's size); the calibrated default (60
training pairs, patience 300) is timed once more at the end.

Prints JSON with:
* the median wall time of one generation in paper-sized runs (copies and elites are not
  re-evaluated under fixed training noise), and the time to evaluate all 800 genomes of an
  evolved population (the final one of a 1000-generation run) on the 15 training pairs, which is
  what every generation costs when training noise is resampled;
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

from monitorgp.evolve import CALIBRATED, PAPER_LITERAL, evolve
from monitorgp.language import GenomeBatch
from monitorgp.sim import Condition, evaluate

CONDITION = Condition(0.2, (2.0, 10.0))


def timed_run(seed: int, params, keep: list | None = None) -> dict:
    start = time.perf_counter()
    result = evolve(CONDITION, seed, params, threads=1)
    seconds = time.perf_counter() - start
    if keep is not None:
        keep.append(result)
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
    evolve(CONDITION, 0, replace(PAPER_LITERAL, population=20, max_generations=2), threads=1)  # compile

    runs = [timed_run(seed, PAPER_LITERAL) for seed in range(1, args.seeds + 1)]
    kept: list = []
    full = timed_run(1, replace(PAPER_LITERAL, stagnation_limit=10_000, max_generations=1000), kept)
    final = kept[0].state
    batch = GenomeBatch.uniform(final.commands, final.pointers)
    trials = CONDITION.trials(1, PAPER_LITERAL.training_pairs)
    full_evaluation = []
    for _ in range(7):
        start = time.perf_counter()
        evaluate(batch, trials, threads=1)
        full_evaluation.append(time.perf_counter() - start)
    calibrated = timed_run(1, CALIBRATED)
    print(json.dumps({
        "benchmark": "evolve",
        "condition": CONDITION.label(),
        "threads": 1,
        "population": PAPER_LITERAL.population,
        "training_pairs": PAPER_LITERAL.training_pairs,
        "median_generation_ms": statistics.median(r["median_generation_ms"] for r in runs),
        "evolved_population_full_evaluation_ms": round(1000 * statistics.median(full_evaluation), 3),
        "median_paper_run_seconds": statistics.median(r["seconds"] for r in runs),
        "thousand_generation_run_seconds": full["seconds"],
        "runs": runs,
        "thousand_generation_run": full,
        "calibrated_run": calibrated,  # the default GA (60 training pairs, longer patience)
    }, indent=2))


if __name__ == "__main__":
    main()
