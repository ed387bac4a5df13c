"""Where one default run's wall time goes, and the evaluator's speed beside a C interpreter.

One run of the default GA on one core, stored with checkpoints as ``monitorgp evolve`` stores it
(``experiment.run_stored`` into a fresh SQLite store), its wall time split by what the time was
spent on. Each piece of work is timed where the run calls it, and each moment belongs to the
innermost piece running then, so the shares add up to the whole:

* evaluation: the evaluator scoring the generations' genomes (the compiled kernel and its
  Python wrapper), the time to beat;
* trials: drawing pairs and their noise tables (world.make_trials);
* keys: behaviour keys of new genomes (language.behaviour_keys), the behaviour cache's lookups;
* archive: the behaviour cells and the archive's update;
* breeding: selection, crossover, mutation and the copies of the next population;
* other GA bookkeeping: what is left of the generation loop (the cache's dictionaries, the
  training reward, state and logbook rows);
* checkpoints: serialising the state and writing it, with the logbook rows, to the store;
* final selection: choosing the result among the elite on unseen pairs (its evaluations included);
* report pairs: the reported fitness on pairs the search never saw (its evaluations included);
* retest and store: the retest on the test pairs and the final write.

The evaluator's figure is executed commands per second (the model's count, passes skipped by its
exact shortcuts included, as a command-by-command interpreter would count them). With
``--c-reference PATH`` (a build of ../shared/perf/limit.c, see its README) the C interpreter's own
figures on its two workloads are printed beside it, measured in the same sitting.

    python benchmarks/bench_run.py [--noise 1] [--distance 2-10] [--seed 5] [--c-reference /tmp/limit]

Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import tempfile
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

import numba

CATEGORIES = ("evaluation", "trials", "keys", "archive", "breeding", "other GA bookkeeping", "checkpoints",
              "final selection", "report pairs", "retest and store")


class Clock:
    """Exclusive wall time per category: a moment counts for the innermost category running."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.stack: list[tuple[str, float]] = []
        self.commands = 0  # executed commands of every evaluation
        self.evaluated_trials = 0
        self.evaluator_seconds = 0.0  # time in the evaluator, whatever it served

    @contextmanager
    def measure(self, category: str):
        now = time.perf_counter()
        if self.stack:  # pause the enclosing category
            outer, since = self.stack[-1]
            self.seconds[outer] += now - since
        self.stack.append((category, now))
        try:
            yield
        finally:
            now = time.perf_counter()
            inner, since = self.stack.pop()
            self.seconds[inner] += now - since
            if self.stack:
                outer, _ = self.stack[-1]
                self.stack[-1] = (outer, now)


def instrument(clock: Clock) -> None:
    """Wrap the functions a run calls, each in its category (module attributes, for this process)."""
    from monitorgp import sim
    from monitorgp.evolve import archive, loop, scoring
    from monitorgp.experiment import runs, store
    from monitorgp.sim import world

    def wrap(owner, name, category):
        original = getattr(owner, name)

        def wrapped(*args, **kwargs):
            with clock.measure(category):
                return original(*args, **kwargs)

        setattr(owner, name, wrapped)

    evaluate = scoring.evaluate  # the name the Scorer calls

    def evaluated(*args, **kwargs):
        # Counted as the final selection's or the report's when it serves them.
        inside = [c for c, _ in clock.stack if c in ("final selection", "report pairs")]
        start = time.perf_counter()
        with clock.measure(inside[-1] if inside else "evaluation"):
            result = evaluate(*args, **kwargs)
        clock.evaluator_seconds += time.perf_counter() - start
        clock.commands += result.executed_commands
        clock.evaluated_trials += result.measures.shape[0] * result.measures.shape[1]
        return result

    scoring.evaluate = evaluated
    for owner in (world, sim):
        wrap(owner, "make_trials", "trials")
    wrap(scoring, "behaviour_keys", "keys")
    wrap(scoring, "behaviour_cells", "archive")
    wrap(archive.Archive, "update", "archive")
    wrap(loop, "breed", "breeding")
    wrap(loop, "next_generation", "other GA bookkeeping")
    wrap(loop, "initial_state", "other GA bookkeeping")
    wrap(loop, "final_selection", "final selection")
    wrap(loop, "reported", "report pairs")
    wrap(store.Store, "save_progress", "checkpoints")
    wrap(store.Store, "finish_run", "retest and store")
    wrap(runs, "retest", "retest and store")


def c_reference(path: str) -> dict:
    """The C interpreter's executed commands per second on its two workloads (best of three)."""
    figures = {}
    for name, args in (("random", ["800", "15"]), ("pr-loop", ["800", "15", "pr"])):
        best = 0.0
        for _ in range(3):
            out = subprocess.run([path, *args], capture_output=True, text=True, check=True).stdout
            best = max(best, float(re.search(r"= ([\d.]+) M commands/s", out).group(1)))
        figures[name] = round(best * 1e6)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noise", type=float, default=1.0)
    parser.add_argument("--distance", default="2-10")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--c-reference", help="a build of ../shared/perf/limit.c")
    args = parser.parse_args()
    lo, hi = (float(v) for v in args.distance.split("-"))

    from monitorgp.experiment import RunSpec, Store, run_stored
    from monitorgp.experiment.runner import warm_up
    from monitorgp.sim import Condition

    numba.set_num_threads(1)
    for part in ("evaluator", "variation"):
        warm_up(part)  # compile (or load the cache) outside the timing
    clock = Clock()
    instrument(clock)
    spec = RunSpec(Condition(args.noise, (lo, hi)), args.seed)
    with tempfile.TemporaryDirectory() as tmp:
        store = Store.open(Path(tmp) / "bench.db")
        start = time.perf_counter()
        with clock.measure("other"):
            record = run_stored(store, spec, checkpoint_every=10, threads=1)
        wall = time.perf_counter() - start
        store.close()
    seconds = {c: clock.seconds.get(c, 0.0) for c in (*CATEGORIES, "other")}
    out = {
        "benchmark": "run",
        "condition": spec.condition.label(),
        "seed": args.seed,
        "threads": 1,
        "wall_seconds": round(wall, 3),
        "generations": record.generations,
        "trials": record.trials,
        "share": {c: round(s / wall, 4) for c, s in seconds.items()},
        "seconds": {c: round(s, 3) for c, s in seconds.items()},
        "evaluator": {
            "executed_commands": clock.commands,
            "trials": clock.evaluated_trials,
            "seconds": round(clock.evaluator_seconds, 3),
            "commands_per_second": round(clock.commands / clock.evaluator_seconds),
            "microseconds_per_trial": round(1e6 * clock.evaluator_seconds / clock.evaluated_trials, 3),
        },
        "numba": numba.__version__,
    }
    if args.c_reference:
        out["c_reference_commands_per_second"] = c_reference(args.c_reference)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
