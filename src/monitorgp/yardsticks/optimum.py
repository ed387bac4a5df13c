"""The tuned optimum of one condition under one model: every baseline family tuned and scored.

:func:`optimum_task` is a pure work unit that any executor can run: given a definition (the
condition, the model's parameters, the training and test pairs) it tunes every family of
:mod:`.baselines` on the training pairs and scores each winner on the test pairs, trial by trial.
Its result is plain JSON data, kept in the store under the definition's key
(:meth:`~monitorgp.experiment.Store.save_optimum`), so a killed selection resumes and a second
one over the same conditions and models recomputes nothing.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..config import build, to_dict
from ..language import parse_program
from ..sim import STORED_BASE, Condition, SimParams, evaluate
from .baselines import CHOICE_STREAM, FAMILIES, tune
from .bayes import BayesPolicy, run_bayes
from .judging import score

#: Bump when a family's grid or programs change: optima stored under an older version are not reused.
BASELINES_VERSION = 4


def optimum_definition(condition: Condition, sim: SimParams, train_seed: int, train_pairs: int,
                       test_seed: int, test_pairs: int) -> dict[str, Any]:
    """Everything the tuned optimum of a condition depends on."""
    return {
        "condition": condition.as_dict(),
        "sim": to_dict(sim),
        "train_seed": int(train_seed),
        "train_pairs": int(train_pairs),
        "test_seed": int(test_seed),
        "test_pairs": int(test_pairs),
        "baselines_version": BASELINES_VERSION,
    }


def definition_params(definition: dict[str, Any]) -> tuple[Condition, SimParams]:
    condition = Condition(definition["condition"]["noise"], tuple(definition["condition"]["distance"]))
    return condition, build(SimParams, definition["sim"], "stored optimum [sim]", STORED_BASE)


def optimum_task(definition: dict[str, Any], threads: int | None = 1) -> dict[str, Any]:
    """Tune every family for the definition's condition and model; plain data, per-trial test fitness."""
    started = time.perf_counter()
    condition, sim = definition_params(definition)
    train = condition.trials(definition["train_seed"], definition["train_pairs"], sim)
    test = condition.test_trials(definition["test_seed"], definition["test_pairs"], sim)
    choosing = condition.trials(definition["train_seed"], definition["train_pairs"], sim, stream=CHOICE_STREAM)
    families = []
    for family in FAMILIES:
        tuned = tune(family, train, test, sim, condition.distance, threads, choosing=choosing)
        if tuned is None:
            continue
        measured = evaluate(parse_program(tuned.program, source=f"{family} baseline", language=sim.language),
                            test, sim, threads)
        readings = measured.measure("readings")[0]
        families.append({
            "family": family,
            "parameters": tuned.parameters,
            "program": tuned.program,
            "train_fitness": tuned.train_fitness,
            "choice_fitness": tuned.choice_fitness,
            "test_fitness": tuned.test_fitness,
            "candidates": tuned.candidates,
            "readings": float(readings.mean()),
            "one_reading_share": float(np.mean(readings == 1)),
            "hits": float(measured.measure("hits")[0].mean()),
            "test_trials": [round(float(v), 3) for v in measured.measure("fitness")[0]],
        })
    nothing = score([], test, sim, threads).nothing_per_trial
    return {
        "families": families,
        "nothing": float(nothing.mean()),
        "nothing_trials": [round(float(v), 3) for v in nothing],
        "seconds": time.perf_counter() - started,
    }


def bayes_definition(definition: dict[str, Any]) -> dict[str, Any]:
    """The definition of the Bayes policy's score on an optimum's test pairs (stored beside it)."""
    return {**definition, "yardstick": "bayes"}


def bayes_task(definition: dict[str, Any]) -> dict[str, Any]:
    """The Bayes policy of the one-dimensional task on the definition's test pairs, trial by trial."""
    started = time.perf_counter()
    condition, sim = definition_params(definition)
    test = condition.test_trials(definition["test_seed"], definition["test_pairs"], sim)
    result = run_bayes(test, condition.distance, sim, BayesPolicy(condition.noise, condition.distance, sim))
    return {"bayes": result.test_fitness, "bayes_trials": [round(float(v), 3) for v in result.trial_fitness],
            "readings": result.readings, "seconds": time.perf_counter() - started}
