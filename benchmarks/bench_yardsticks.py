"""Wall time of the yardsticks of the whole paper grid (15 cells), as `monitorgp yardsticks` runs them.

Each cell: the ten baseline families tuned on 150 training pairs, the Bayes policy on the 30 test
pairs and on 200 simulated pairs (its bound), the relaxation upper bound, the clairvoyant bound.
Cells run in parallel on the local executor, the longest paths first; nothing is cached here.

    python benchmarks/bench_yardsticks.py [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import time

from monitorgp.experiment import load_preset, make_executor
from monitorgp.yardsticks.study import yardstick_definition, yardstick_task


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    paper = load_preset("paper")
    executor = make_executor(args.workers)
    started = time.perf_counter()
    futures = {}
    for cell in sorted(paper.cells(), key=lambda c: -c.condition.distance[1]):
        futures[executor.submit(yardstick_task, yardstick_definition(paper, cell))] = cell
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
