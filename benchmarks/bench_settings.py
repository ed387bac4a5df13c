"""Wall time of two GA settings, paired, on the paper's grid: the ratio a time goal is stated in.

For each of the 15 cells of the `paper` preset and each seed, one ``monitorgp evolve`` run of
each setting, on one thread, into a fresh store. A cell's seeds run side by side (one process a
seed, so two seeds fill two cores), the two settings one after the other, their order alternating
from cell to cell, so that a drift of the machine's speed during the call falls on both alike.
Prints one JSON object: each setting's total seconds, and A / B.

    python benchmarks/bench_settings.py --a confirmed --b raced-dup [--set-a training_pairs=180] [--seeds 101 102]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from monitorgp.experiment import load_preset


def run_pair(setting: str, sets: list[str], noise: float, distance: tuple[float, float], seeds: list[int],
             folder: Path) -> float:
    """Seconds until every seed's run of ``setting`` at one cell has finished, side by side."""
    started = time.perf_counter()
    processes = []
    for seed in seeds:
        store = folder / f"{setting}-{noise}-{distance[0]}-{seed}-{time.monotonic_ns()}.db"
        command = [sys.executable, "-m", "monitorgp", "evolve", "--noise", str(noise), "--distance",
                   f"{distance[0]:g}-{distance[1]:g}", "--seed", str(seed), "--ga-settings", setting,
                   "--threads", "1", "--db", str(store)]
        for assignment in sets:
            command += ["--set", assignment]
        processes.append(subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
    for process in processes:
        _, err = process.communicate()
        if process.returncode != 0:
            raise SystemExit(f"bench_settings: a run of {setting} failed: {err.strip().splitlines()[-1:]}")
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--a", required=True, help="the setting measured (a named GA setting)")
    parser.add_argument("--b", required=True, help="the setting it is measured beside")
    parser.add_argument("--set-a", action="append", default=[], metavar="NAME=VALUE", help="an override of A")
    parser.add_argument("--set-b", action="append", default=[], metavar="NAME=VALUE", help="an override of B")
    parser.add_argument("--seeds", type=int, nargs="+", default=[101, 102])
    args = parser.parse_args()
    arms = {"a": (args.a, args.set_a), "b": (args.b, args.set_b)}
    seconds = {"a": 0.0, "b": 0.0}
    with tempfile.TemporaryDirectory() as folder:
        for index, cell in enumerate(load_preset("paper").cells()):
            order = ("a", "b") if index % 2 == 0 else ("b", "a")
            for arm in order:
                setting, sets = arms[arm]
                seconds[arm] += run_pair(setting, sets, cell.condition.noise, cell.condition.distance, args.seeds,
                                         Path(folder))
    print(json.dumps({
        "a": {"setting": args.a, "set": args.set_a, "seconds": round(seconds["a"], 1)},
        "b": {"setting": args.b, "set": args.set_b, "seconds": round(seconds["b"], 1)},
        "seeds": args.seeds, "cells": 15, "a_over_b": round(seconds["a"] / seconds["b"], 3),
    }))


if __name__ == "__main__":
    main()
