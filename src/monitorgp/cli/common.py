"""What every command shares: the app, user errors, and parsers of option values."""

from __future__ import annotations

import math
import re
from pathlib import Path

import typer

from .. import strategies
from ..config import ConfigError, build, parse_scalar
from ..evolve import DEFAULT_GA, GAParams, build_params
from ..language import Genome, ProgramSyntaxError, parse_program
from ..sim import DEFAULT_PARAMS, MODELS, SimParams

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Learn an agent's monitoring strategy by genetic programming (Atkin & Cohen, 1993).",
)


# Options that several commands share.
PROGRAM_ARGUMENT = typer.Argument(..., help="Program file (.mgp) or a reference strategy name.")
NOISE_OPTION = typer.Option(0.2, "--noise", "-w", help="Sensor noise w (variance = w·distance).")
DISTANCE_OPTION = typer.Option("2-10", "--distance", "-d", help="Start distance D or range LO-HI.")
JSON_OPTION = typer.Option(False, "--json", help="Print one JSON object.")
MODEL_OPTION = typer.Option("default", "--model", help=f"Named model ({', '.join(MODELS)}): the base of the simulator parameters.")


class UserError(Exception):
    """A mistake in the user's input: reported in one line, exit status 2."""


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


def model_params(name: str) -> SimParams:
    """The ``--model`` named ``name``."""
    if name not in MODELS:
        raise UserError(f"--model: expected one of {', '.join(MODELS)}, got {name!r}")
    return MODELS[name]


#: The most training / test pairs a command draws at once: their noise tables stay well within
#: the evaluator's limit, and tuning or reading strategies on more tells nothing new.
MAX_TRAINING_PAIRS = 10_000
MAX_TEST_PAIRS = 20_000


def check_positive(option: str, value: int, most: int | None = None) -> int:
    if value <= 0:
        raise UserError(f"{option}: expected a positive integer, got {value}")
    if most is not None and value > most:
        raise UserError(f"{option}: at most {most}, got {value}")
    return value


#: Program files are read whole; evolved programs have 30 lines, hand-written ones a few hundred.
MAX_PROGRAM_BYTES = 1 << 20


def load_program(spec: str) -> Genome:
    """A program file, or the name of a shipped reference strategy (see ``strategies``)."""
    path = Path(spec)
    if not path.exists() and spec in strategies.names():
        return strategies.load(spec)
    try:
        if path.stat().st_size > MAX_PROGRAM_BYTES:
            raise UserError(f"{spec}: a program file of at most {MAX_PROGRAM_BYTES // 2**20} MiB is expected, "
                            f"this one has {path.stat().st_size // 2**20} MiB")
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
            if not sep or not name.strip():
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


