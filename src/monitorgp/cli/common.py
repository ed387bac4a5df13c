"""What every command shares: the app, the shared options, and loading programs and parameters.

Option values are checked by the validation layer (:mod:`.inputs`) while the command line is
parsed; this module reads what they name.
"""

from __future__ import annotations

from pathlib import Path

import typer

from .. import strategies
from ..config import ConfigError, build, parse_scalar
from ..evolve import DEFAULT_GA, GAParams, build_params
from ..files import FileInputError, read_text
from ..language import Genome, ProgramSyntaxError, parse_program
from ..sim import DEFAULT_PARAMS, MODELS, SimParams
from . import inputs
from .inputs import UserError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Learn an agent's monitoring strategy by genetic programming (Atkin & Cohen, 1993).",
)


# Options that several commands share; their values are checked by the validation layer (inputs).
PROGRAM_ARGUMENT = typer.Argument(..., parser=inputs.PROGRAM, metavar="PROGRAM",
                                  help="Program file (.mgp) or a reference strategy name.")
NOISE_OPTION = typer.Option(0.2, "--noise", "-w", parser=inputs.NOISE, metavar="W",
                            help="Sensor noise w (variance = w·distance).")
DISTANCE_OPTION = typer.Option("2-10", "--distance", "-d", parser=inputs.DISTANCE, metavar="D|LO-HI",
                               help="Start distance D or range LO-HI.")
JSON_OPTION = typer.Option(False, "--json", help="Print one JSON object.")
MODEL_OPTION = typer.Option("default", "--model", parser=inputs.OneOf(MODELS), metavar="NAME",
                            help=f"Named model ({', '.join(MODELS)}): the base of the simulator parameters.")
CONFIG_OPTION = typer.Option(None, "--config", parser=inputs.CONFIG, metavar="FILE",
                             help="TOML file with [ga] and [sim] tables.")
SET_OPTION = typer.Option([], "--set", parser=inputs.ASSIGNMENT, metavar="NAME=VALUE",
                          help="Override any parameter: NAME=VALUE (repeatable).")


def seed_option(default: int, help: str, *flags: str):
    """A seed option (``--seed``/``-s`` unless other flags are given)."""
    return typer.Option(default, *(flags or ("--seed", "-s")), parser=inputs.SEED, metavar="SEED", help=help)


def count_option(default: int | None, flag: str, most: int, help: str, *flags: str):
    """A positive count of at most ``most``."""
    return typer.Option(default, flag, *flags, parser=inputs.count(most), metavar="N", help=help)


def model_params(name: str) -> SimParams:
    """The ``--model`` named ``name``."""
    if name not in MODELS:
        raise UserError(f"--model: expected one of {', '.join(MODELS)}, got {name!r}")
    return MODELS[name]


#: The most training / test pairs a command draws at once: their noise tables stay well within
#: the evaluator's limit, and tuning or reading strategies on more tells nothing new.
MAX_TRAINING_PAIRS = 10_000
MAX_TEST_PAIRS = 20_000


def load_program(spec: str) -> Genome:
    """A program file, or the name of a shipped reference strategy (see ``strategies``)."""
    if not Path(spec).exists() and spec in strategies.names():
        return strategies.load(spec)
    try:
        text = read_text(spec, "program file")
    except FileInputError as exc:
        raise UserError(str(exc)) from None
    try:
        return parse_program(text, source=spec)
    except ProgramSyntaxError as exc:
        raise UserError(str(exc)) from None


def load_toml(path: Path) -> dict:
    import tomllib

    try:
        text = read_text(path, "TOML file")
    except FileInputError as exc:
        raise UserError(str(exc)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: invalid TOML ({exc})") from None


def resolve_parameters(
    config: Path | None, sets: list[str], ga: GAParams = DEFAULT_GA, sim: SimParams = DEFAULT_PARAMS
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
            ga = build_params(_table(data, "ga", config), f"{config} [ga]", ga)
            sim = build(SimParams, _table(data, "sim", config), f"{config} [sim]", sim)
        ga_values: dict = {}
        sim_values: dict = {}
        for item in sets:
            name, sep, value = item.partition("=")
            if not sep or not name.strip():  # the option's parser refuses these; other callers may not
                raise UserError(f"--set: expected NAME=VALUE, got {item!r}")
            name = name.strip()
            if name.startswith("sim."):
                sim_values[name[4:]] = parse_scalar(value)
            else:
                ga_values[name.removeprefix("ga.")] = parse_scalar(value)
        ga = build_params(ga_values, "--set", ga)
        sim = build(SimParams, sim_values, "--set sim", sim)
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    return ga, sim


def _table(data: dict, name: str, path: Path) -> dict:
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise UserError(f"{path}: {name} must be a table ([{name}])")
    return table


def command_count(count: float) -> str:
    """A count of executed commands in few characters: 391M, 2.3G."""
    if count >= 1e9:
        return f"{count / 1e9:.1f}G"
    if count >= 1e6:
        return f"{count / 1e6:.0f}M"
    return f"{count / 1e3:.0f}k"
