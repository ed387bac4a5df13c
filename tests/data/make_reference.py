"""Writes tests/data/reference_results.json: run it with the code whose results are the reference.

The file in the repository was written before the evaluator's speed work; the test
``tests/test_reference.py`` reproduces every number in it.

    python tests/data/make_reference.py
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from monitorgp.evolve import CALIBRATED, PAPER_LITERAL
from monitorgp.experiment import RunSpec
from monitorgp.experiment.runs import advance, retest
from monitorgp.language import GenomeBatch, format_program, parse_program, random_batch
from monitorgp.sim import MODELS, Condition, evaluate, make_trials
from monitorgp.yardsticks.baselines import FAMILIES, family_grid

RUNS = [
    ("default", "calibrated", 0.2, (2.0, 10.0), 11, {"population": 300, "max_generations": 120}),
    ("small-obstacle", "calibrated", 0.2, (1.0, 4.0), 12, {"population": 300, "max_generations": 120}),
    ("small-obstacle", "paper-literal", 1.0, (2.0, 10.0), 15, {"population": 200, "max_generations": 60}),
    ("default", "calibrated", 0.0, (1.0, 4.0), 13, {"population": 200, "max_generations": 60, "training_noise": "resample"}),
    ("default", "calibrated", 1.0, (15.0, 18.0), 14, {"population": 300, "max_generations": 100}),
]


def digest(measures: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(measures).tobytes()).hexdigest()


def main() -> None:
    out = {"made_with": "the version before the evaluator's speed work", "runs": [], "evaluations": []}
    for model, settings, w, d, seed, overrides in RUNS:
        ga = replace(CALIBRATED if settings == "calibrated" else PAPER_LITERAL, **overrides)
        spec = RunSpec(Condition(w, d), seed, ga, MODELS[model], test_seed=seed + 100)
        result = advance(spec, None, None)
        tests = retest(spec, result.state.best_genome)
        out["runs"].append({
            "model": model, "ga_settings": settings, "noise": w, "distance": list(d), "seed": seed,
            "overrides": overrides, "test_seed": seed + 100, "best_program": format_program(result.state.best_genome),
            "train_fitness": result.best_fitness, "test_fitness": sum(x["fitness"] for x in tests) / len(tests),
            "generations": result.generations, "evaluations": int(result.logbook[-1].total_evaluations),
        })
    for model in ("default", "small-obstacle"):
        sim = MODELS[model]
        for w, d in ((0.2, (2.0, 10.0)), (5.0, (1.0, 4.0)), (0.0, (15.0, 18.0))):
            batch = random_batch(np.random.default_rng(7), 400, 30)
            ev = evaluate(batch, make_trials(3, 15, d, w, sim), sim, threads=1)
            out["evaluations"].append({
                "model": model, "noise": w, "distance": list(d), "genomes_seed": 7, "genomes": 400, "length": 30,
                "trials_seed": 3, "trials": 15, "measures_sha256": digest(ev.measures),
                "mean_fitness": float(ev.fitness.mean()),
            })
        for w, d in ((0.2, (2.0, 10.0)), (3.0, (15.0, 18.0))):
            for family in FAMILIES:
                grid = family_grid(family, d, sim)
                batch = GenomeBatch.from_genomes([parse_program(c.text) for c in grid])
                ev = evaluate(batch, make_trials(5, 15, d, w, sim), sim, threads=1)
                out["evaluations"].append({
                    "model": model, "noise": w, "distance": list(d), "family": family, "trials_seed": 5,
                    "trials": 15, "programs": len(grid), "measures_sha256": digest(ev.measures),
                    "mean_fitness": float(ev.fitness.mean()),
                })
    Path(__file__).with_name("reference_results.json").write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
