"""Commands that read strategies and write reports: analyze, report."""

from __future__ import annotations

import json
import math
from pathlib import Path

import typer
from rich.console import Console

from .common import (
    DISTANCE_OPTION,
    JSON_OPTION,
    MODEL_OPTION,
    NOISE_OPTION,
    PROGRAM_ARGUMENT,
    app,
    count_option,
    load_program,
    model_params,
    seed_option,
)
from .inputs import DIRECTORY, Distances, condition
from .store import DB_OPTION, open_store
from .study import write_study_report

#: Trials a strategy is read from (each is traced command by command).
MAX_ANALYZED_PAIRS = 2_000


@app.command()
def analyze(
    program: str = PROGRAM_ARGUMENT,
    noise: float = NOISE_OPTION,
    distance: Distances = DISTANCE_OPTION,
    pairs: int = count_option(100, "--pairs", MAX_ANALYZED_PAIRS, "Trials to read the strategy from.", "-n"),
    seed: int = seed_option(0, "Seed of the (test-stream) trials."),
    as_json: bool = JSON_OPTION,
    model: str = MODEL_OPTION,
) -> None:
    """Read a program's strategy: labels with constants and confidence, effective program, measures.

    Docs: docs/analysis.md.
    """
    from ..reading import describe, read_strategy

    sim = model_params(model)
    cell = condition(noise, distance, sim)
    genome = load_program(program)
    reading = read_strategy(genome, cell.test_trials(seed, pairs, sim), sim)
    analysis = describe(genome)
    if as_json:
        out = reading.as_dict() | {
            "program": analysis.original, "noise": noise, "distance": list(cell.distance),
            "pairs": pairs, "seed": seed, "model": model, "removed_commands": analysis.removed,
            "moves": [{"index": m.index, "segment": str(m.segment), "kind": m.kind} for m in analysis.moves],
        }
        typer.echo(json.dumps(_finite(out), indent=2))
        return
    console = Console(highlight=False)
    say = lambda text: console.print(text, markup=False, soft_wrap=True)  # noqa: E731
    say(f"strategy: {reading.text}   ({cell.label()}, {pairs} trials)")
    for label in reading.labels:
        constants = ", ".join(f"{k} = {v:g}" for k, v in label.constants.items())
        say(f"  {label.text:<24} confidence {label.confidence:.2f}" + (f"   ({constants})" if constants else ""))
    say(f"effective program ({analysis.removed} of {genome.length} commands removed, {analysis.level}):")
    say(analysis.effective.rstrip())
    kinds = {}
    for m in analysis.moves:
        kinds[m.kind] = kinds.get(m.kind, 0) + 1
    say("moves: " + (", ".join(f"{n} {k}" for k, n in kinds.items()) or "none"))
    m = reading.measures
    pr_constant = "–" if math.isnan(m["pr_constant"]) else f"{m['pr_constant']:.2f}"
    say(f"measures: fitness {m['fitness']:.1f}, readings {m['readings']:.2f}, monitoring cost {m['monitor_cost']:.1f}, "
        f"{100 * m['pr_share']:.0f}% of the distance under PR, PR constant {pr_constant}, hits {m['hits']:.2f}")


def _finite(value):
    """JSON has no NaN: undefined measures (a PR constant without PR moves) become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


@app.command()
def report(
    db: Path = DB_OPTION,
    out: Path = typer.Option(Path("report"), "--out", parser=DIRECTORY, metavar="DIR",
                             help="Directory for report.html, summary.md, figures."),
    name: str | None = typer.Option(None, "--experiment", help="The experiment (default: the only one)."),
) -> None:
    """Write the study report: an HTML page, its figures as PNG and a Markdown summary.

    Docs: docs/analysis.md.
    """
    with open_store(db, create=False, readonly=True) as store:
        path = write_study_report(store, name, out)
    typer.echo(f"report written to {path} (figures and summary.md beside it)")
