"""The evolve command: one condition, one seed, stored and resumable."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console

from ..config import ConfigError, build, to_dict
from ..evolve import GAParams
from ..sim import Condition
from .common import (
    MODEL_OPTION,
    UserError,
    app,
    check_noise,
    check_positive,
    model_params,
    parse_distance,
    resolve_parameters,
)


@app.command()
def evolve(
    noise: float = typer.Option(0.2, "--noise", "-w", help="Sensor noise w."),
    distance: str = typer.Option("2-10", "--distance", "-d", help="Start distance range LO-HI."),
    seed: int = typer.Option(0, "--seed", "-s", help="Run seed: training pairs, noise, GA."),
    population: int | None = typer.Option(None, "--population", help="Population size (800)."),
    max_generations: int | None = typer.Option(None, "--max-generations", help="Generation limit (1000)."),
    stagnation: int | None = typer.Option(None, "--stagnation", help="Stop after K generations without improvement (calibrated 300, paper-literal 120)."),
    ga_settings: str = typer.Option("calibrated", "--ga-settings",
                                    help="Base GA settings: calibrated (default), calibrated-v1 (before issue 15), resampled (training noise drawn afresh every 10 generations) or paper-literal."),
    config: Path | None = typer.Option(None, "--config", help="TOML file with [ga] and [sim] tables."),
    sets: list[str] = typer.Option([], "--set", help="Override any parameter: NAME=VALUE (repeatable)."),
    db: Path = typer.Option(Path("results.db"), "--db", help="SQLite results database."),
    checkpoint_every: int = typer.Option(10, "--checkpoint-every", help="Generations between checkpoints."),
    test_seed: int = typer.Option(0, "--test-seed", help="Seed of the condition's test pairs."),
    threads: int | None = typer.Option(None, "--threads", help="Evaluator threads (default: all cores)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object at the end."),
    model: str = MODEL_OPTION,
) -> None:
    """Evolve a monitoring strategy for one condition; resumes an interrupted run."""
    from ..experiment import RunSpec, Store, StoreError, run_stored

    check_noise(noise)
    condition = Condition(noise, parse_distance(distance))
    explicit = {}
    for option, name, value, least in (("--population", "population", population, 2),
                                       ("--max-generations", "max_generations", max_generations, 0),
                                       ("--stagnation", "stagnation_limit", stagnation, 1)):
        if value is not None:
            if value < least:
                raise UserError(f"{option}: expected an integer of at least {least}, got {value}")
            explicit[name] = value
    from ..evolve import GA_SETTINGS

    if ga_settings not in GA_SETTINGS:
        raise UserError(f"--ga-settings: expected {' or '.join(GA_SETTINGS)}, got {ga_settings!r}")
    ga, sim = resolve_parameters(config, sets, GA_SETTINGS[ga_settings], model_params(model))
    try:
        ga = build(GAParams, explicit, "options", ga)
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    from ..experiment import check_sizes

    try:
        check_sizes(ga, sim)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    check_positive("--checkpoint-every", checkpoint_every)
    if threads is not None:
        check_positive("--threads", threads)
    spec = RunSpec(condition, seed, ga, sim, test_seed)
    try:
        store = Store.open(db)
    except StoreError as exc:
        raise UserError(str(exc)) from None
    console = Console(stderr=True, highlight=False)
    with store, _EvolutionDisplay(console, ga, condition, seed, enabled=not as_json) as display:
        try:
            record = run_stored(store, spec, checkpoint_every, display.generation, display.resumed, threads)
        except StoreError as exc:
            raise UserError(str(exc)) from None
    result = {
        "best_program": record.best_program,
        "train_fitness": record.best_fitness,
        "test_fitness": record.test_fitness,
        "generations": record.generations,
        "stop_reason": record.stop_reason,
        "evaluations": record.evaluations,
        "seed": seed,
        "noise": noise,
        "distance": list(condition.distance),
        "test_seed": test_seed,
        "db": str(db),
        "run_id": record.id,
        "parameters": {"ga": to_dict(ga), "sim": to_dict(sim)},
    }
    if as_json:
        typer.echo(json.dumps(result, indent=2))
        return
    out = Console(highlight=False)
    out.print(record.best_program, markup=False, end="")
    out.print(
        f"training fitness {record.best_fitness:.2f} on {ga.training_pairs} pairs; "
        f"test fitness {record.test_fitness:.2f} on {ga.test_pairs} fresh pairs; "
        f"{record.generations} generations ({record.stop_reason}); run {record.id} in {db}",
        markup=False, soft_wrap=True,
    )


class _EvolutionDisplay:
    """Live progress of one run: generation, best and mean fitness, stagnation, rates."""

    def __init__(self, console: Console, ga: GAParams, condition: Condition, seed: int, enabled: bool):
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.ga = ga
        self.enabled = enabled and console.is_terminal
        self.progress = Progress(
            TextColumn("{task.description}"), BarColumn(bar_width=20), TextColumn("{task.fields[status]}"),
            TimeElapsedColumn(), console=console, disable=not self.enabled, transient=False,
        )
        self.task = self.progress.add_task(f"{condition.label()}, seed {seed}", total=ga.max_generations,
                                           status="starting")

    def __enter__(self):
        self.progress.__enter__()
        return self

    def __exit__(self, *exc):
        self.progress.__exit__(*exc)

    def resumed(self, state) -> None:
        if state is not None and self.enabled:
            self.progress.console.print(f"resuming from the checkpoint after generation {state.generation}")

    def generation(self, state, row) -> None:
        if not self.enabled:
            return
        status = (f"gen {row.generation:4d}  best {row.best_so_far:8.2f}  mean {row.mean:8.2f}  "
                  f"stagnant {row.stagnation:3d}/{self.ga.stagnation_limit}  "
                  f"p_m {row.mutation_rate:.4f}  p_c {row.crossover_rate:.3f}")
        self.progress.update(self.task, completed=row.generation, status=status)


