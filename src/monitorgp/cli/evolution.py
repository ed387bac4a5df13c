"""The evolve command: one condition, one seed, stored and resumable."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console

from ..config import to_dict
from ..evolve import (
    DEFAULT_SETTING,
    GA_SETTINGS,
    SETTING_MEANINGS,
    SETTING_NAMES,
    GAParams,
    build_params,
    values_in_settings,
)
from ..sim import Condition
from .common import (
    CONFIG_OPTION,
    DISTANCE_OPTION,
    MODEL_OPTION,
    NOISE_OPTION,
    SET_OPTION,
    UserError,
    app,
    model_params,
    resolve_parameters,
    seed_option,
)
from .inputs import WORKERS, Distances, Integer, OneOf, condition
from .interrupts import check, resumable
from .store import CHECKPOINT_OPTION, db_option

#: --population, --max-generations, --stagnation: positive here, bounded by the GA's own checks.
_GA_COUNT = Integer(1, 10**15, "a positive integer")

_SETTINGS_HELP = "Base GA settings: " + "; ".join(f"{name}: {SETTING_MEANINGS[name]}" for name in SETTING_NAMES) + "."


@app.command()
def evolve(
    noise: float = NOISE_OPTION,
    distance: Distances = DISTANCE_OPTION,
    seed: int = seed_option(0, "Run seed: training pairs, noise, GA."),
    population: int | None = typer.Option(None, "--population", parser=_GA_COUNT, metavar="N",
                                          help=f"Population size ({values_in_settings('population')})."),
    max_generations: int | None = typer.Option(None, "--max-generations", parser=_GA_COUNT, metavar="N",
                                               help=f"Generation limit ({values_in_settings('max_generations')})."),
    stagnation: int | None = typer.Option(None, "--stagnation", parser=_GA_COUNT, metavar="K",
                                          help="Stop after K generations without improvement "
                                          f"({values_in_settings('stagnation_limit')})."),
    ga_settings: str = typer.Option(DEFAULT_SETTING, "--ga-settings", parser=OneOf(GA_SETTINGS), metavar="NAME",
                                    help=_SETTINGS_HELP),
    config: Path | None = CONFIG_OPTION,
    sets: list[str] = SET_OPTION,
    db: Path = db_option(),
    checkpoint_every: int = CHECKPOINT_OPTION,
    test_seed: int = seed_option(0, "Seed of the condition's test pairs.", "--test-seed"),
    threads: int | None = typer.Option(None, "--threads", parser=WORKERS, metavar="N",
                                       help="Evaluator threads (default: all cores)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object at the end."),
    model: str = MODEL_OPTION,
) -> None:
    """Evolve a monitoring strategy for one condition; resumes an interrupted run.

    Docs: docs/evolution.md.
    """
    from ..experiment import RunSpec, Store, StoreError, definition_key, run_stored

    ga, sim = _parameters(ga_settings, config, sets, model, {"--population": ("population", population),
                                                            "--max-generations": ("max_generations", max_generations),
                                                            "--stagnation": ("stagnation_limit", stagnation)})
    spec = RunSpec(condition(noise, distance, sim), seed, ga, sim, test_seed)
    try:
        store = Store.open(db)
    except StoreError as exc:
        raise UserError(str(exc)) from None
    console = Console(stderr=True, highlight=False)

    def stored() -> str:
        record = store.run(definition_key(spec.definition()))  # read only: nothing is written here
        progress = None if record is None else store.progress(record.id)
        where = "no generation yet" if progress is None else f"generation {progress[0]}"
        return (f"the run is stored in {db} up to its last checkpoint ({where}, every {checkpoint_every} "
                "generations); the same command resumes")

    with store, resumable(stored), _EvolutionDisplay(console, ga, spec.condition, seed,
                                                     enabled=not as_json) as display:
        try:
            def generation(state, row) -> None:
                check()  # an interrupt lost where it was first raised
                display.generation(state, row)

            record = run_stored(store, spec, checkpoint_every, generation, display.resumed, threads)
        except StoreError as exc:
            raise UserError(str(exc)) from None
    _print_result(record, spec, db, as_json)


def _parameters(ga_settings: str, config: Path | None, sets: list[str], model: str,
                options: dict[str, tuple[str, int | None]]):
    """The run's (GA, simulator) parameters: the named settings, then the config file and
    ``--set``, then the options given, each checked where it was given."""
    ga, sim = resolve_parameters(config, sets, GA_SETTINGS[ga_settings], model_params(model))
    try:
        for option, (name, value) in options.items():
            if value is not None:
                ga = build_params({name: value}, option, ga)
        ga.check_fits(sim)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    return ga, sim


def _print_result(record, spec, db: Path, as_json: bool) -> None:
    ga, condition = spec.params, spec.condition
    result = {
        "best_program": record.best_program,
        "train_fitness": record.best_fitness,
        # The result's fitness on pairs neither the search nor its final choice saw (report_pairs;
        # null when not measured): unlike train_fitness, not flattered by the choice.
        "reported_fitness": record.reported_fitness,
        "test_fitness": record.test_fitness,
        "generations": record.generations,
        "stop_reason": record.stop_reason,
        "evaluations": record.evaluations,
        "trials": record.trials,
        # the commands those trials executed, by the model's count: the run's cost on no machine in
        # particular
        "commands": record.commands,
        "seed": spec.seed,
        "noise": condition.noise,
        "distance": list(condition.distance),
        "test_seed": spec.test_seed,
        "db": str(db),
        "run_id": record.id,
        "parameters": {"ga": to_dict(ga), "sim": to_dict(spec.sim)},
    }
    if as_json:
        typer.echo(json.dumps(result, indent=2))
        return
    out = Console(highlight=False)
    out.print(record.best_program, markup=False, end="")
    out.print(
        f"training fitness {record.best_fitness:.2f} on {ga.training_pairs} pairs; "
        + (f"reported fitness {record.reported_fitness:.2f} on {ga.report_pairs} unseen pairs; "
           if record.reported_fitness is not None else "") +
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


