"""Evaluations saved by the behaviour cache: genomes that run the same commands are scored once.

Runs the calibrated GA on a few cells twice — keyed by what a program can run (the default:
dead handlers, unused operands and out-of-range values do not count) and keyed by the raw genome
bytes (the cache before the behaviour keys) — and prints, per run, the genomes evaluated per generation
with each key, the share saved, the wall time of each, and that both runs end identically.

    python benchmarks/bench_cache.py [--generations 200] [--population 800]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np

from monitorgp.evolve import CALIBRATED, Scorer, evolve
from monitorgp.sim import Condition

CELLS = ((0.2, (2.0, 10.0), 1), (1.0, (15.0, 18.0), 3), (0.0, (1.0, 4.0), 5))


def raw_keys(scorer, commands: np.ndarray, pointers: np.ndarray) -> list[bytes]:
    return [c.tobytes() + q.tobytes() for c, q in zip(commands, pointers, strict=True)]


def run(condition: Condition, seed: int, params, keyed_by_behaviour: bool):
    original = Scorer._keys_of
    if not keyed_by_behaviour:
        Scorer._keys_of = raw_keys  # the scoring seam's keys, by raw bytes for the comparison
    try:
        started = time.perf_counter()
        result = evolve(condition, seed, params, threads=1)
        return result, time.perf_counter() - started
    finally:
        Scorer._keys_of = original


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=200)
    parser.add_argument("--population", type=int, default=800)
    args = parser.parse_args()
    params = replace(CALIBRATED, population=args.population, max_generations=args.generations)
    rows = []
    for w, distance, seed in CELLS:
        condition = Condition(w, distance)
        new, new_seconds = run(condition, seed, params, True)
        old, old_seconds = run(condition, seed, params, False)
        assert new.best_genome == old.best_genome and new.best_fitness == old.best_fitness
        assert new.generations == old.generations
        per_new = np.mean([r.evaluations for r in new.logbook[1:]])
        per_old = np.mean([r.evaluations for r in old.logbook[1:]])
        rows.append({"cell": condition.label(), "seed": seed, "generations": new.generations,
                     "evaluated_per_generation": round(float(per_new), 1),
                     "evaluated_per_generation_raw_key": round(float(per_old), 1),
                     "share_saved": round(1 - float(per_new / per_old), 3),
                     "seconds": round(new_seconds, 2), "seconds_raw_key": round(old_seconds, 2),
                     "speedup": round(old_seconds / new_seconds, 2), "same_result": True})
    print(json.dumps({"benchmark": "behaviour cache", "population": args.population, "threads": 1,
                      "runs": rows}, indent=2))


if __name__ == "__main__":
    main()
