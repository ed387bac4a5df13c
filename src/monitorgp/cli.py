"""The ``monitorgp`` command. It parses options, calls the library's layers and prints.

Every user mistake (a bad option value, an unreadable or malformed file) ends in one line on
stderr, ``monitorgp: error: …``, and exit status 2 — never a traceback.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from . import __version__, strategies
from .config import ConfigError, build, parse_scalar, to_dict
from .evolve import PAPER, GAParams
from .language import Genome, ProgramSyntaxError, format_program, parse_program, random_genome
from .sim import DEFAULT_PARAMS, Condition, SimParams, evaluate, make_trials, trace

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Learn an agent's monitoring strategy by genetic programming (Atkin & Cohen, 1993).",
)


class UserError(Exception):
    """A mistake in the user's input: reported in one line, exit status 2."""


# ----------------------------------------------------------------------------- input parsing

_NUMBER = r"[0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?"
_DISTANCE = re.compile(rf"\s*({_NUMBER})\s*(?:-\s*({_NUMBER})\s*)?")


def parse_distance(text: str) -> tuple[float, float]:
    """``"5"`` → (5, 5); ``"2-10"`` → (2, 10). Raises UserError naming the option."""
    match = _DISTANCE.fullmatch(text)
    if match is None:
        raise UserError(f"--distance: expected D or LO-HI with positive numbers, got {text!r}")
    lo = float(match.group(1))
    hi = float(match.group(2)) if match.group(2) is not None else lo
    if lo <= 0:
        raise UserError(f"--distance: distances must be positive, got {text!r}")
    if lo > hi:
        raise UserError(f"--distance: LO must not exceed HI, got {text!r}")
    return lo, hi


def check_noise(noise: float) -> float:
    if not (math.isfinite(noise) and noise >= 0):
        raise UserError(f"--noise: expected a non-negative number w, got {noise:g}")
    return noise


def check_positive(option: str, value: int) -> int:
    if value <= 0:
        raise UserError(f"{option}: expected a positive integer, got {value}")
    return value


def load_program(spec: str) -> Genome:
    """A program file, or the name of a shipped reference strategy (see ``strategies``)."""
    path = Path(spec)
    if not path.exists() and spec in strategies.names():
        return strategies.load(spec)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        known = ", ".join(strategies.names())
        raise UserError(f"{spec}: no such program file (nor a reference strategy: {known})") from None
    except OSError as exc:
        raise UserError(f"{spec}: cannot read program file ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UserError(f"{spec}: not a text file (byte {exc.start} is not UTF-8)") from None
    try:
        return parse_program(text, source=spec)
    except ProgramSyntaxError as exc:
        raise UserError(str(exc)) from None


# ----------------------------------------------------------------------------- commands


@app.command()
def simulate(
    program: str = typer.Argument(..., help="Program file (.mgp) or a reference strategy name."),
    noise: float = typer.Option(0.2, "--noise", "-w", help="Sensor noise w (variance = w·distance)."),
    distance: str = typer.Option("2-10", "--distance", "-d", help="Start distance D or range LO-HI."),
    pairs: int = typer.Option(15, "--pairs", "-n", help="Number of (start, goal) pairs."),
    seed: int = typer.Option(0, "--seed", "-s", help="Seed of the pairs and the sensor noise."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object instead of tables."),
    with_trace: bool = typer.Option(False, "--trace", help="Include every executed command."),
    plot: Path | None = typer.Option(None, "--plot", help="Write a PNG of the paths and readings."),
) -> None:
    """Run a program on N seeded pairs and report each trial and the mean fitness."""
    check_noise(noise)
    lo_hi = parse_distance(distance)
    check_positive("--pairs", pairs)
    genome = load_program(program)
    if plot is not None and plot.suffix.lower() != ".png":
        raise UserError(f"--plot: expected a file name ending in .png, got {str(plot)!r}")
    trials = make_trials(seed, pairs, lo_hi, noise, DEFAULT_PARAMS)
    traced = trace(genome, trials, DEFAULT_PARAMS)
    fitness = float(evaluate(genome, trials, DEFAULT_PARAMS).fitness[0])
    if plot is not None:
        from .analysis.trajectories import plot_trials

        try:
            plot_trials(traced, str(plot), title=f"{program}: w={noise:g}, d={distance}, seed {seed}")
        except OSError as exc:
            raise UserError(f"--plot: cannot write {str(plot)!r} ({exc.strerror or exc})") from None
    text = format_program(genome)
    if as_json:
        out = {
            "program": text,
            "noise": noise,
            "distance": list(lo_hi),
            "seed": seed,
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


def load_toml(path: Path) -> dict:
    import tomllib

    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        return tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: invalid TOML ({exc})") from None


def resolve_parameters(
    config: Path | None, sets: list[str], ga: GAParams = PAPER, sim: SimParams = DEFAULT_PARAMS
) -> tuple[GAParams, SimParams]:
    """Defaults, then a config file's [ga] and [sim] tables, then ``--set NAME=VALUE``.

    NAME is a GA field (``population``, or ``ga.population``) or a simulator field
    (``sim.monitor_cost``).
    """
    try:
        if config is not None:
            data = load_toml(config)
            unknown = set(data) - {"ga", "sim"}
            if unknown:
                raise UserError(f"{config}: unknown table [{sorted(unknown)[0]}] (expected [ga] and [sim])")
            ga = build(GAParams, _table(data, "ga", config), f"{config} [ga]", ga)
            sim = build(SimParams, _table(data, "sim", config), f"{config} [sim]", sim)
        ga_values: dict = {}
        sim_values: dict = {}
        for item in sets:
            name, sep, value = item.partition("=")
            if not sep or not name.strip():
                raise UserError(f"--set: expected NAME=VALUE, got {item!r}")
            name = name.strip()
            if name.startswith("sim."):
                sim_values[name[4:]] = parse_scalar(value)
            else:
                ga_values[name.removeprefix("ga.")] = parse_scalar(value)
        ga = build(GAParams, ga_values, "--set", ga)
        sim = build(SimParams, sim_values, "--set sim", sim)
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    return ga, sim


def _table(data: dict, name: str, path: Path) -> dict:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise UserError(f"{path}: {name} must be a table ([{name}])")
    return table


@app.command()
def evolve(
    noise: float = typer.Option(0.2, "--noise", "-w", help="Sensor noise w."),
    distance: str = typer.Option("2-10", "--distance", "-d", help="Start distance range LO-HI."),
    seed: int = typer.Option(0, "--seed", "-s", help="Run seed: training pairs, noise, GA."),
    population: int | None = typer.Option(None, "--population", help="Population size (800)."),
    max_generations: int | None = typer.Option(None, "--max-generations", help="Generation limit (1000)."),
    stagnation: int | None = typer.Option(None, "--stagnation", help="Stop after K generations without improvement (120)."),
    config: Path | None = typer.Option(None, "--config", help="TOML file with [ga] and [sim] tables."),
    sets: list[str] = typer.Option([], "--set", help="Override any parameter: NAME=VALUE (repeatable)."),
    db: Path = typer.Option(Path("results.db"), "--db", help="SQLite results database."),
    checkpoint_every: int = typer.Option(10, "--checkpoint-every", help="Generations between checkpoints."),
    test_seed: int = typer.Option(0, "--test-seed", help="Seed of the condition's test pairs."),
    threads: int | None = typer.Option(None, "--threads", help="Evaluator threads (default: all cores)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object at the end."),
) -> None:
    """Evolve a monitoring strategy for one condition; resumes an interrupted run."""
    from .experiment import RunSpec, Store, StoreError, run_stored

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
    ga, sim = resolve_parameters(config, sets)
    ga = build(GAParams, explicit, "options", ga)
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


@app.command()
def show(
    program: str = typer.Argument(..., help="Program file (.mgp) or a reference strategy name."),
) -> None:
    """Print a program's canonical text."""
    typer.echo(format_program(load_program(program)), nl=False)


@app.command("random")
def random_program(
    seed: int = typer.Option(0, "--seed", "-s", help="Seed of the random genome."),
    length: int = typer.Option(30, "--length", "-l", help="Number of commands."),
) -> None:
    """Print a random genome (uniform commands, operands and handler pointers) as text."""
    check_positive("--length", length)
    typer.echo(format_program(random_genome(np.random.default_rng(seed), length)), nl=False)


@app.command("strategies")
def list_strategies() -> None:
    """List the reference strategies shipped with monitorgp."""
    for name in strategies.names():
        typer.echo(f"{name:<14} {strategies.description(name)}")


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"monitorgp {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version_callback, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    """Learn an agent's monitoring strategy by genetic programming (Atkin & Cohen, 1993)."""


# ----------------------------------------------------------------------------- entry point


def _fail(message: str) -> int:
    one_line = " ".join(str(message).split())
    print(f"monitorgp: error: {one_line}", file=sys.stderr)
    return 2


def run(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status instead of exiting."""
    try:
        result = app(args=argv, prog_name="monitorgp", standalone_mode=False)
    except UserError as exc:
        return _fail(str(exc))
    except (typer.Abort, KeyboardInterrupt):
        print("monitorgp: interrupted", file=sys.stderr)
        return 130
    except typer.TyperException as exc:  # usage errors: bad option values, unknown options
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        return _fail(message)
    return result if isinstance(result, int) else 0


def main() -> None:
    sys.exit(run())
