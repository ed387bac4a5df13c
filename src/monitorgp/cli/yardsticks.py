"""Commands for the yardsticks: baselines (one condition) and yardsticks (a stored experiment)."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console

from ..evolve import DEFAULT_GA
from .common import (
    DISTANCE_OPTION,
    JSON_OPTION,
    MAX_TEST_PAIRS,
    MAX_TRAINING_PAIRS,
    MODEL_OPTION,
    NOISE_OPTION,
    app,
    count_option,
    model_params,
    seed_option,
)
from .inputs import Distances, condition
from .store import DB_OPTION, SCHEDULER_OPTION, WORKERS_OPTION, open_store
from .study import compute_yardsticks

#: The longest program the baselines may be limited to (the longest tuned program has a few hundred).
MAX_COMMANDS = 100_000


@app.command()
def baselines(
    noise: float = NOISE_OPTION,
    distance: Distances = DISTANCE_OPTION,
    pairs: int = count_option(150, "--pairs", MAX_TRAINING_PAIRS, "Training pairs the families are tuned on.", "-n"),
    seed: int = seed_option(0, "Seed of the training pairs."),
    test_pairs: int = count_option(30, "--test-pairs", MAX_TEST_PAIRS, "Test pairs the winners are scored on."),
    test_seed: int = seed_option(0, "Seed of the test pairs.", "--test-seed"),
    as_json: bool = JSON_OPTION,
    model: str = MODEL_OPTION,
    max_commands: int = count_option(
        DEFAULT_GA.genome_length, "--max-commands", MAX_COMMANDS,
        "Only programs of at most this many commands compete: by default what the default GA's genome "
        "can express, as in the yardsticks."),
    any_length: bool = typer.Option(False, "--any-length", help="Lift the limit: programs of any length compete."),
) -> None:
    """Tune every baseline family on training pairs; print the best of each with its program.

    By default only programs the default GA's genome can express compete (as in the yardsticks a
    study computes), so that the baselines are what evolution could have found.

    Docs: docs/yardsticks.md.
    """
    from ..yardsticks import (
        clairvoyant_bound,  # noqa: F401  (documented alongside)
        nothing_fitness,
        trial_bounds,
        tune_all,
    )

    sim = model_params(model)
    cell = condition(noise, distance, sim)
    limit = None if any_length else max_commands
    train = cell.trials(seed, pairs, sim)
    test = cell.test_trials(test_seed, test_pairs, sim)
    tuned = tune_all(train, test, sim, distance=cell.distance, max_commands=limit)
    limit_text = "programs of any length" if limit is None else f"programs of at most {limit} commands"
    nothing = nothing_fitness(test, sim)
    bound = float(trial_bounds(test, sim).mean())
    if as_json:
        typer.echo(json.dumps({
            "noise": noise, "distance": list(cell.distance), "model": model, "training_pairs": pairs, "seed": seed,
            "test_pairs": test_pairs, "test_seed": test_seed, "max_commands": limit,
            "nothing": nothing, "clairvoyant_bound": bound,
            "families": [{"family": b.family, "parameters": b.parameters, "program": b.program,
                          "train_fitness": b.train_fitness, "test_fitness": b.test_fitness,
                          "candidates": b.candidates} for b in tuned],
        }, indent=2))
        return
    console = Console(highlight=False)
    say = lambda text: console.print(text, markup=False, soft_wrap=True)  # noqa: E731
    say(f"{cell.label()}: {limit_text}, tuned on {pairs} training pairs (seed {seed}), "
        f"scored on {test_pairs} test pairs")
    for b in tuned:
        parameters = ", ".join(f"{k} = {v:g}" for k, v in b.parameters.items())
        say(f"\n{b.family} ({parameters}): train {b.train_fitness:.1f}, test {b.test_fitness:.1f} "
            f"(best of {b.candidates})")
        say(b.program.rstrip())
    say(f"\ndoing nothing: test {nothing:.1f}; clairvoyant bound: test {bound:.1f}")


@app.command()
def yardsticks(
    db: Path = DB_OPTION,
    name: str | None = typer.Option(None, "--experiment", help="The experiment (default: the only one)."),
    workers: int | None = WORKERS_OPTION,
    scheduler: str | None = SCHEDULER_OPTION,
) -> None:
    """Compute and store every cell's yardsticks: nothing, baselines, Bayes policy, clairvoyant.

    Docs: docs/yardsticks.md.
    """
    store = open_store(db)
    with store:
        for line in compute_yardsticks(store, name, workers, scheduler):
            typer.echo(line)
