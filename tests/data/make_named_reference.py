"""Writes tests/data/named_settings_reference.json: short runs of named settings, to be reproduced
bit for bit by tests/test_reference.py whatever is changed later. Run it only to add a setting
(with the code whose results are the reference), never to make a failing test pass.

    python tests/data/make_named_reference.py
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from monitorgp.evolve import GA_SETTINGS
from monitorgp.experiment import RunSpec
from monitorgp.experiment.runs import advance, retest
from monitorgp.language import format_program
from monitorgp.sim import MODELS, Condition

# (setting, noise, distance, seed, overrides): small runs, but past fresh draws of noise and the
# final choice, so every mechanism the setting switches on takes part.
RUNS = [
    ("raced-dup", 1.0, (2.0, 10.0), 21, {"population": 150, "max_generations": 50}),
    ("resampled-raced", 1.0, (2.0, 10.0), 21, {"population": 150, "max_generations": 50}),
    ("resampled-raced", 0.2, (15.0, 18.0), 22, {"population": 150, "max_generations": 45}),
    ("confirmed", 1.0, (2.0, 10.0), 21, {"population": 150, "max_generations": 60}),
    ("polished", 1.0, (2.0, 10.0), 21, {"population": 150, "max_generations": 60}),
]


def run_record(setting: str, noise: float, distance: tuple[float, float], seed: int, overrides: dict) -> dict:
    spec = RunSpec(Condition(noise, distance), seed, replace(GA_SETTINGS[setting], **overrides), MODELS["default"],
                   test_seed=seed + 100)
    result = advance(spec, None, None)
    tests = retest(spec, result.state.best_genome)
    return {"ga_settings": setting, "noise": noise, "distance": list(distance), "seed": seed, "overrides": overrides,
            "test_seed": seed + 100, "best_program": format_program(result.state.best_genome),
            "train_fitness": result.best_fitness, "test_fitness": sum(t["fitness"] for t in tests) / len(tests),
            "generations": result.generations, "trials": result.state.trials,
            "commands": result.state.executed_commands}


if __name__ == "__main__":
    records = [run_record(*run) for run in RUNS]
    path = Path(__file__).parent / "named_settings_reference.json"
    path.write_text(json.dumps({"runs": records}, indent=1) + "\n")
    print(f"wrote {path}")
