"""Wall time of the yardsticks of the whole paper grid (15 cells), as `monitorgp yardsticks` runs them.

Each cell: the ten baseline families tuned on the training pairs of its 10 runs (150 pairs),
the Bayes policy on the 30 test pairs and on 200 simulated pairs (its bound), the relaxation upper
bound, the clairvoyant bound. Cells run in parallel on the local executor.

    python benchmarks/bench_yardsticks.py [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import time

from monitorgp.experiment import load_preset, make_executor
from monitorgp.yardsticks.study import yardstick_task


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    paper = load_preset("paper")
    executor = make_executor(args.workers)
    started = time.perf_counter()
    futures = {}
    for cell in paper.cells():
        seeds = [paper.run_seed(cell, r) for r in range(paper.seeds_per_cell)]
        futures[executor.submit(yardstick_task, cell.condition, seeds, paper.ga.training_pairs,
                                paper.test_seed(cell), paper.ga.test_pairs, paper.sim)] = cell
    cells = []
    while futures:
        for future in executor.wait_first(list(futures)):
            cell = futures.pop(future)
            y = future.result()
            best = max(y["baselines"], key=lambda b: b["train_fitness"])
            cells.append({"cell": cell.label, "seconds": round(y["seconds"], 2), "nothing": round(y["nothing"], 1),
                          "best_baseline": round(best["test_fitness"], 1), "best_family": best["family"],
                          "bayes": round(y["bayes"], 1), "bayes_gap": round(y["bounds"]["upper_bound"] - y["bounds"]["policy_value"], 1),
                          "clairvoyant": round(y["clairvoyant"], 1)})
    seconds = time.perf_counter() - started
    executor.close()
    print(json.dumps({"benchmark": "yardsticks", "grid": "paper (15 cells)", "workers": executor.workers,
                      "seconds": round(seconds, 1), "minutes": round(seconds / 60, 2),
                      "cells": sorted(cells, key=lambda c: c["cell"])}, indent=2))


if __name__ == "__main__":
    main()
