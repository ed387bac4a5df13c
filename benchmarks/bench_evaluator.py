"""Executed commands per second of the evaluator: compiled (one thread) vs. JIT disabled.

Workload: 800 random genomes of length 30 × 15 training trials (w = 0.2, distance 2–10), five
different random populations. Both figures come from the same run on the same machine: the
interpreted figure is measured in a child process started with NUMBA_DISABLE_JIT=1.

    python benchmarks/bench_evaluator.py [--repeats N]

Prints one JSON object; ``ratio`` = compiled / interpreted commands per second.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time

import numpy as np

POPULATION, LENGTH, TRIALS, POPULATIONS = 800, 30, 15, 5


def workload():
    from monitorgp.language import random_batch
    from monitorgp.sim import make_trials

    trials = make_trials(2024, TRIALS, (2.0, 10.0), 0.2)
    batches = [random_batch(np.random.default_rng(seed), POPULATION, LENGTH) for seed in range(POPULATIONS)]
    return batches, trials


def measure(repeats: int) -> dict:
    """Median seconds per population evaluation and commands per second, in this process."""
    from monitorgp.sim import evaluate

    batches, trials = workload()
    commands = [evaluate(b, trials, threads=1).executed_commands for b in batches]  # also warms up
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        for b in batches:
            evaluate(b, trials, threads=1)
        seconds.append(time.perf_counter() - start)
    per_round = statistics.median(seconds)
    return {
        "commands_per_round": int(sum(commands)),
        "seconds_per_round": per_round,
        "commands_per_second": sum(commands) / per_round,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="timed rounds (compiled)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure(args.repeats)))
        return
    import numba

    compiled = measure(args.repeats)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    child = subprocess.run(
        [sys.executable, __file__, "--child", "--repeats", "3"],
        env=env, check=True, capture_output=True, text=True,
    )
    interpreted = json.loads(child.stdout)
    assert interpreted["commands_per_round"] == compiled["commands_per_round"], "kernels disagree"
    print(json.dumps({
        "benchmark": "evaluator",
        "workload": f"{POPULATIONS} x {POPULATION} random genomes of length {LENGTH} x {TRIALS} trials",
        "threads": 1,
        "compiled_commands_per_second": round(compiled["commands_per_second"]),
        "interpreted_commands_per_second": round(interpreted["commands_per_second"]),
        "ratio": round(compiled["commands_per_second"] / interpreted["commands_per_second"], 1),
        "compiled_ms_per_population": round(1000 * compiled["seconds_per_round"] / POPULATIONS, 3),
        "executed_commands_per_population": compiled["commands_per_round"] // POPULATIONS,
        "numba": numba.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
    }, indent=2))


if __name__ == "__main__":
    main()
