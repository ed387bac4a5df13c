"""Results stored before the evaluator was made faster are reproduced bit for bit.

``tests/data/reference_results.json`` was written by the code of the commit before that work:
five evolutionary runs (best program, training and test fitness, generations, evaluations) and
the per-trial measures of random genomes and of every baseline family's programs, as SHA-256 of
their float64 bytes. Any change that alters a single result fails here; the number of genome
evaluations may only fall (a genome that runs the same commands as a known one is not evaluated).

``tests/data/named_settings_reference.json`` holds short runs of named settings, written when each
was named (``tests/data/make_named_reference.py``): every number of them, trials and commands
included, is reproduced too.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from monitorgp.evolve import CALIBRATED_V1, PAPER_LITERAL
from monitorgp.experiment import RunSpec
from monitorgp.experiment.runs import advance, retest
from monitorgp.language import GenomeBatch, format_program, parse_program, random_batch
from monitorgp.sim import MODELS, Condition, evaluate, make_trials
from monitorgp.yardsticks.baselines import family_grid

REFERENCE = json.loads((Path(__file__).parent / "data" / "reference_results.json").read_text())


@pytest.mark.parametrize("run", REFERENCE["runs"], ids=lambda r: f"{r['model']}-{r['noise']}-{r['distance']}")
def test_a_stored_run_is_reproduced_exactly(run):
    # "calibrated" when the reference was made: today's calibrated-v1.
    base = CALIBRATED_V1 if run["ga_settings"] == "calibrated" else PAPER_LITERAL
    spec = RunSpec(Condition(run["noise"], tuple(run["distance"])), run["seed"], replace(base, **run["overrides"]),
                   MODELS[run["model"]], test_seed=run["test_seed"])
    result = advance(spec, None, None)
    tests = retest(spec, result.state.best_genome)
    assert format_program(result.state.best_genome) == run["best_program"]
    assert result.best_fitness == run["train_fitness"]
    assert sum(t["fitness"] for t in tests) / len(tests) == run["test_fitness"]
    assert result.generations == run["generations"]
    # The cache on what a program can run saves evaluations, never adds any.
    assert int(result.logbook[-1].total_evaluations) <= run["evaluations"]


NAMED = json.loads((Path(__file__).parent / "data" / "named_settings_reference.json").read_text())


@pytest.mark.parametrize("run", NAMED["runs"], ids=lambda r: f"{r['ga_settings']}-{r['noise']}-{r['distance']}")
def test_a_named_setting_reproduces_its_stored_run_exactly(run):
    """Short runs of named settings (tests/data/make_named_reference.py), stored when the setting
    was named: a later change to the code may make them faster, never different."""
    from tests.data.make_named_reference import run_record

    again = run_record(run["ga_settings"], run["noise"], tuple(run["distance"]), run["seed"], run["overrides"])
    assert again == run


def _digest(measures: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(measures).tobytes()).hexdigest()


@pytest.mark.parametrize("case", REFERENCE["evaluations"],
                         ids=lambda c: f"{c['model']}-{c['noise']}-{c['distance']}-{c.get('family', 'random')}")
def test_stored_measures_are_reproduced_exactly(case):
    sim = MODELS[case["model"]]
    distance = tuple(case["distance"])
    trials = make_trials(case["trials_seed"], case["trials"], distance, case["noise"], sim)
    if "family" in case:
        # A family's grid lists the programs of the reference's version first, in order, and the
        # programs added since after them (yardsticks.baselines): the reference's are its prefix.
        grid = family_grid(case["family"], distance, sim)
        assert len(grid) >= case["programs"]
        batch = GenomeBatch.from_genomes([parse_program(c.text) for c in grid[:case["programs"]]])
    else:
        batch = random_batch(np.random.default_rng(case["genomes_seed"]), case["genomes"], case["length"])
    measures = evaluate(batch, trials, sim, threads=1).measures
    assert _digest(measures) == case["measures_sha256"]
