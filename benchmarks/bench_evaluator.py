"""Executed commands per second of the evaluator on one thread, on two workloads.

* ``random``: 800 random genomes of length 30 × 15 training trials (w = 0.2, distance 2–10),
  five different random populations — the first generations of a run;
* ``pr-loop``: 800 copies of the PR(0.4) loop program (`pr`: read, stop within 1, LOOP EVA 3 ×
  LOOP 4 × MOVE, up to 10 readings) × 15 trials (w = 1, distance 2–10) — the long loops that
  evolved programs spend their time in;
* ``evolved``: the population of a calibrated run (w = 0.2, distance 15–18, seed 3) after 200
  generations × its 60 training pairs — what the GA really evaluates: most trials end at the
  step budget in loops that idle, press on the obstacle or walk in the open.

"Executed commands" are the model's count (the ``steps`` measure): passes of a loop that the
kernel skips because they repeat the previous one exactly (kernel.repeated_passes) count as
executed, as they would in a command-by-command interpreter such as the C one.

The compiled figures are compared with the same code run with JIT disabled (measured in a child
process started with NUMBA_DISABLE_JIT=1, on the random workload, whose command counts must agree).
With ``--c-reference PATH`` (a build of ../shared/perf/limit.c, a plain C interpreter of the same
language; its README says how) the C figures on its two workloads are measured in the same
sitting, each round of C beside a round of this evaluator, and the median ratio is printed:
``../shared/perf/side_by_side.py`` measures the same way.

    python benchmarks/bench_evaluator.py [--repeats N] [--c-reference /tmp/limit]

Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time

import numpy as np

POPULATION, LENGTH, TRIALS, POPULATIONS = 800, 30, 15, 5
#: The C reference's arguments for the workload of the same name.
C_WORKLOADS = {"random": ["800", "15"], "pr-loop": ["800", "15", "pr"]}


def workload(name: str):
    from monitorgp import strategies
    from monitorgp.language import GenomeBatch, random_batch
    from monitorgp.sim import make_trials

    if name == "evolved":
        from monitorgp.evolve import Scorer, evolve
        from monitorgp.sim import Condition

        condition = Condition(0.2, (15.0, 18.0))
        state = evolve(condition, 3, threads=1, max_new_generations=200).state
        return [GenomeBatch.uniform(state.commands, state.pointers)], Scorer(condition, 3).fixed_trials()

    if name == "random":
        trials = make_trials(2024, TRIALS, (2.0, 10.0), 0.2)
        return [random_batch(np.random.default_rng(seed), POPULATION, LENGTH) for seed in range(POPULATIONS)], trials
    trials = make_trials(2024, TRIALS, (2.0, 10.0), 1.0)
    return [GenomeBatch.from_genomes([strategies.load("pr")] * POPULATION)], trials


def measure(name: str, repeats: int) -> dict:
    """Median seconds per round (every batch once) and commands per second, in this process."""
    from monitorgp.sim import evaluate

    batches, trials = workload(name)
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
        # On a shared machine the fastest round is the least disturbed one: printed beside the median.
        "best_commands_per_second": sum(commands) / min(seconds),
        "ms_per_population": 1000 * per_round / len(batches),
    }


def c_commands_per_second(path: str, name: str) -> float:
    out = subprocess.run([path, *C_WORKLOADS[name]], capture_output=True, text=True, check=True).stdout
    return float(re.search(r"= ([\d.]+) M commands/s", out).group(1)) * 1e6


def beside_c(path: str, rounds: int = 7) -> dict:
    """Interleaved rounds: C (best of two runs), then this evaluator, per workload; the median ratio."""
    out = {}
    for name in C_WORKLOADS:
        ratios, c_figures = [], []
        for _ in range(rounds):
            c = max(c_commands_per_second(path, name) for _ in range(2))
            ours = measure(name, 3)["best_commands_per_second"]
            ratios.append(ours / c)
            c_figures.append(c)
        out[name] = {"c_commands_per_second": round(statistics.median(c_figures)),
                     "ratio_to_c": round(statistics.median(ratios), 2),
                     "rounds": [round(r, 2) for r in ratios]}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15, help="timed rounds (compiled)")
    parser.add_argument("--c-reference", help="a build of ../shared/perf/limit.c, run beside this evaluator")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(measure("random", args.repeats)))
        return
    import numba

    figures = {name: measure(name, args.repeats) for name in ("random", "pr-loop", "evolved")}
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    child = subprocess.run([sys.executable, __file__, "--child", "--repeats", "3"], env=env, check=True,
                           capture_output=True, text=True)
    interpreted = json.loads(child.stdout)
    assert interpreted["commands_per_round"] == figures["random"]["commands_per_round"], "kernels disagree"
    out = {"benchmark": "evaluator", "threads": 1, "workloads": {}}
    for name, f in figures.items():
        out["workloads"][name] = {
            "commands_per_second": round(f["commands_per_second"]),
            "best_round_commands_per_second": round(f["best_commands_per_second"]),
            "ms_per_population": round(f["ms_per_population"], 3),
            "executed_commands_per_population": f["commands_per_round"] // (POPULATIONS if name == "random" else 1),
        }
    if args.c_reference:
        for name, beside in beside_c(args.c_reference).items():
            out["workloads"][name].update(beside)
    out["interpreted_commands_per_second"] = round(interpreted["commands_per_second"])
    out["compiled_over_interpreted"] = round(figures["random"]["commands_per_second"]
                                             / interpreted["commands_per_second"], 1)
    out.update({"numba": numba.__version__, "python": platform.python_version(), "machine": platform.machine()})
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
