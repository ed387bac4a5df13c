"""Commands on single programs: simulate, show, random, strategies."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from .. import strategies
from ..language import format_program, random_genome
from ..sim import make_trials, outcomes, trace
from .common import (
    DISTANCE_OPTION,
    JSON_OPTION,
    MODEL_OPTION,
    NOISE_OPTION,
    PROGRAM_ARGUMENT,
    UserError,
    app,
    count_option,
    load_program,
    model_params,
    seed_option,
)
from .inputs import PNG, Distances, condition

#: Most pairs ``simulate`` reports (a row each), and with ``--trace`` (every command of each).
MAX_SIMULATED_PAIRS = 100_000
MAX_TRACED_PAIRS = 1_000
#: The longest random genome ``random`` prints (a line each).
MAX_GENOME_LENGTH = 100_000
#: Pairs drawn and run at a time: memory stays bounded whatever ``--pairs`` asks.
CHUNK_PAIRS = 2_000


@app.command()
def simulate(
    program: str = PROGRAM_ARGUMENT,
    noise: float = NOISE_OPTION,
    distance: Distances = DISTANCE_OPTION,
    pairs: int = count_option(15, "--pairs", MAX_SIMULATED_PAIRS, "Number of (start, goal) pairs.", "-n"),
    seed: int = seed_option(0, "Seed of the pairs and the sensor noise."),
    as_json: bool = JSON_OPTION,
    with_trace: bool = typer.Option(False, "--trace", help="Include every executed command."),
    plot: Path | None = typer.Option(None, "--plot", parser=PNG, metavar="FILE.png",
                                     help="Write a PNG of the paths and readings."),
    model: str = MODEL_OPTION,
) -> None:
    """Run a program on N seeded pairs and report each trial and the mean fitness.

    Docs: docs/model.md.
    """
    sim = model_params(model)
    lo_hi = condition(noise, distance, sim).distance
    if with_trace and pairs > MAX_TRACED_PAIRS:
        raise UserError(f"--pairs: at most {MAX_TRACED_PAIRS} pairs with --trace (every executed command of "
                        f"each is listed), got {pairs}")
    genome = load_program(program)
    traced = []
    for first in range(0, pairs, CHUNK_PAIRS):
        trials = make_trials(seed, min(CHUNK_PAIRS, pairs - first), lo_hi, noise, sim, first=first)
        traced += (trace if with_trace else outcomes)(genome, trials, sim, first)
    total = 0.0
    for t in traced:  # the kernel's own order of summation: the same mean for any chunking
        total += t.measures["fitness"]
    fitness = total / len(traced)
    if plot is not None:
        from ..report import plot_trials

        shown = trace(genome, make_trials(seed, min(9, pairs), lo_hi, noise, sim), sim)  # the panels drawn
        try:
            plot_trials(shown, str(plot), title=f"{program}: w={noise:g}, d={lo_hi[0]:g}-{lo_hi[1]:g}, seed {seed}", params=sim)
        except OSError as exc:
            raise UserError(f"--plot: cannot write {str(plot)!r} ({exc.strerror or exc})") from None
    text = format_program(genome)
    if as_json:
        out = {
            "program": text,
            "noise": noise,
            "distance": list(lo_hi),
            "seed": seed,
            "model": model,
            "mean_fitness": fitness,
            "trials": [_trial_json(t, with_trace) for t in traced],
        }
        typer.echo(json.dumps(out, indent=2))
        return
    _print_simulation(text, traced, fitness, noise, lo_hi, seed, with_trace, plot)


_TRIAL_FIELDS = ("final_distance", "hits", "monitors", "readings", "monitor_cost", "energy",
                 "steps", "moves", "fitness", "end_reason")


def _trial_json(t, with_trace: bool) -> dict:
    item: dict[str, object] = {"trial": t.trial, "start_distance": t.start_distance}
    item.update({name: t.measures[name] for name in _TRIAL_FIELDS})
    if with_trace:
        item["events"] = t.events
    return item


def _print_simulation(text, traced, fitness, noise, lo_hi, seed, with_trace, plot) -> None:
    console = Console(highlight=False)
    console.print(text, markup=False, end="")
    table = Table(title=f"w = {noise:g}, distance {lo_hi[0]:g}-{lo_hi[1]:g}, seed {seed}")
    for column in ("trial", "start", "final", "hits", "reads", "energy", "steps", "end", "fitness"):
        table.add_column(column, justify="right", no_wrap=True)
    for t in traced:
        m = t.measures
        table.add_row(
            str(t.trial), f"{t.start_distance:.2f}", f"{m['final_distance']:.2f}", str(m["hits"]),
            str(m["readings"]), f"{m['energy']:.1f}", str(m["steps"]), m["end_reason"],
            f"{m['fitness']:.1f}",
        )
    console.print(table)
    if with_trace:
        for t in traced:
            console.print(f"trial {t.trial}:", markup=False)
            for e in t.events:
                reading = f"  -> {e['value']:.3f}" if e["op"] == "MONITOR" else ""
                console.print(
                    f"  {e['step']:4d} {e['segment']:<13} {e['command']:<26} "
                    f"({e['x']:.2f}, {e['y']:.2f}) h{e['heading']}{reading}",
                    markup=False,
                    soft_wrap=True,
                )
    final = np.mean([t.measures["final_distance"] for t in traced])
    hits = sum(t.measures["hits"] for t in traced)
    readings = np.mean([t.measures["readings"] for t in traced])
    console.print(
        f"mean fitness {fitness:.2f} over {len(traced)} trials; mean final distance {final:.3f}; "
        f"{hits} hits; {readings:.2f} readings per trial",
        markup=False,
        soft_wrap=True,
    )
    if plot is not None:
        console.print(f"plot written to {plot}", markup=False)


@app.command()
def show(
    program: str = PROGRAM_ARGUMENT,
) -> None:
    """Print a program's canonical text.

    Docs: docs/model.md.
    """
    typer.echo(format_program(load_program(program)), nl=False)


@app.command("random")
def random_program(
    seed: int = seed_option(0, "Seed of the random genome."),
    length: int = count_option(30, "--length", MAX_GENOME_LENGTH, "Number of commands.", "-l"),
) -> None:
    """Print a random genome (uniform commands, operands and handler pointers) as text.

    Docs: docs/model.md.
    """
    typer.echo(format_program(random_genome(np.random.default_rng(seed), length)), nl=False)


@app.command("strategies")
def list_strategies() -> None:
    """List the reference strategies shipped with monitorgp.

    Docs: docs/analysis.md.
    """
    for name in strategies.names():
        typer.echo(f"{name:<14} {strategies.description(name)}")


