"""The validation layer: every numeric option and file argument of every command is checked here.

Each kind of input is a parser (typer's ``parser=``), so it is checked while the command line is
parsed, before any command body runs: a refused command has started nothing and written nothing.
A mistake is a ``typer.BadParameter`` saying what was expected (typer names the option, "Invalid
value for '--seed'"), which the entry point prints as one line with exit status 2.

What the types cannot know at parse time — the model a noise level or a distance must fit, chosen
by ``--model`` — is checked by :func:`condition`, which every command that takes a condition calls
first. tests/test_cli_inputs.py holds every command to these types and draws arguments of every
kind at them.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, NamedTuple

import typer

from .. import strategies
from ..files import MAX_TEXT_BYTES, file_kind, path_problem
from ..sim import MAX_SEED, Condition, SimParams, check_condition


class UserError(Exception):
    """A mistake in the user's input: reported in one line, exit status 2."""


#: Worker processes or evaluator threads: far beyond any machine, short of exhausting one.
MAX_WORKERS = 4096


class _Checked:
    """A parser of one kind of input; called with the text given (or the option's default)."""

    @staticmethod
    def refuse(message: str) -> None:
        raise typer.BadParameter(message)

    def __call__(self, value: Any) -> Any:
        return None if value is None else self.convert(value)

    def convert(self, value: Any) -> Any:  # pragma: no cover - every kind defines it
        raise NotImplementedError


class Integer(_Checked):
    """An integer from ``least`` to ``most``, written in decimal digits."""

    def __init__(self, least: int, most: int, what: str = "an integer"):
        self.least, self.most, self.what = least, most, what
        self.expected = (f"{what} of at most {most}" if least == 1 and what == "a positive integer"
                         else f"{what} from {least} to {most}")

    def convert(self, value: Any) -> int:
        if isinstance(value, bool):
            self.refuse(f"expected {self.expected}, got {value!r}")
        if isinstance(value, int):
            number = value
        else:
            text = str(value).strip()
            # Digits only, and few enough: int() of a 100 000-digit string is slow and refused.
            if not re.fullmatch(r"[+-]?[0-9]{1,30}", text):
                self.refuse(f"expected {self.expected}, got {_shown(value)}")
            number = int(text)
        if not self.least <= number <= self.most:
            self.refuse(f"expected {self.expected}, got {number}")
        return number


class Number(_Checked):
    """A finite number ≥ ``least`` (and ≤ ``most`` if given)."""

    def __init__(self, least: float = 0.0, most: float | None = None, what: str = "a number"):
        self.least, self.most, self.what = least, most, what

    def _expected(self) -> str:
        if self.most is None:
            return f"{self.what} of at least {self.least:g}"
        return f"{self.what} from {self.least:g} to {self.most:g}"

    def convert(self, value: Any) -> float:
        if isinstance(value, bool):
            self.refuse(f"expected {self._expected()}, got {value!r}")
        try:
            number = float(value)
        except (TypeError, ValueError, OverflowError):
            self.refuse(f"expected {self._expected()}, got {_shown(value)}")
        if not math.isfinite(number) or number < self.least or (self.most is not None and number > self.most):
            self.refuse(f"expected {self._expected()}, got {_shown(value)}")
        return number


_NUMBER = r"[0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?"
_DISTANCE = re.compile(rf"\s*({_NUMBER})\s*(?:-\s*({_NUMBER})\s*)?")


class Distances(NamedTuple):
    """A range of start distances. (A plain ``tuple[float, float]`` annotation would make typer
    ask for two words after ``--distance``; a named tuple is one value, parsed from "LO-HI".)"""

    lo: float
    hi: float


class DistanceRange(_Checked):
    """``D`` or ``LO-HI``: positive finite distances, LO ≤ HI (the model's bound: :func:`condition`)."""

    def convert(self, value: Any) -> Distances:
        if isinstance(value, tuple):
            return Distances(*value)
        text = str(value)
        match = _DISTANCE.fullmatch(text)
        if match is None:
            self.refuse(f"expected D or LO-HI with positive numbers, got {_shown(text)}")
        lo = float(match.group(1))
        hi = float(match.group(2)) if match.group(2) is not None else lo
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo <= 0:
            self.refuse(f"distances must be positive finite numbers, got {_shown(text)}")
        if lo > hi:
            self.refuse(f"LO must not exceed HI, got {_shown(text)}")
        return Distances(lo, hi)


def condition(noise: float, distance: Distances, sim: SimParams) -> Condition:
    """The condition of ``--noise`` and ``--distance``, within the bounds of the model ``sim``
    (:func:`monitorgp.sim.check_condition`: docs/model.md)."""
    try:
        check_condition(noise, distance, sim)
    except ValueError as exc:
        option = "--noise" if str(exc).startswith("noise") else "--distance"
        raise UserError(f"{option}: {exc}") from None
    return Condition(noise, tuple(distance))


def _existing_problem(path: Path) -> str | None:
    problem = path_problem(path)
    return None if problem is None else f"{path} {problem}"


class InputFile(_Checked):
    """An existing regular file of at most ``limit`` bytes (read later with files.read_text)."""

    def __init__(self, what: str = "file", limit: int = MAX_TEXT_BYTES):
        self.what, self.limit = what, limit

    def convert(self, value: Any) -> Path:
        path = Path(value)
        if not path.exists():
            self.refuse(f"{path}: no such {self.what}")
        problem = _existing_problem(path)
        if problem is not None:
            self.refuse(f"{problem}, not a {self.what}")
        if path.stat().st_size > self.limit:
            self.refuse(f"{path}: a {self.what} of at most {self.limit // 2**20} MiB is expected, this one is larger")
        return path


class NameOrFile(_Checked):
    """The name of something shipped (when no such file exists), or a file of it: a program or a
    reference strategy's name, an experiment file or a preset's name."""

    def __init__(self, what: str, names_are: str, names):
        self.what, self.names_are, self.names = what, names_are, names  # names: () -> list of names

    def convert(self, value: Any) -> str:
        spec = str(value)
        if not Path(spec).exists():
            names = self.names()
            if spec in names:
                return spec
            self.refuse(f"{spec}: no such {self.what} (nor {self.names_are}: {', '.join(names)})")
        InputFile(self.what).convert(spec)
        return spec


def _preset_names() -> list[str]:
    from ..experiment import preset_names  # the experiment package only when an experiment is named

    return preset_names()


class StorePath(_Checked):
    """A results database: a regular file, or a path where one can be created (the store checks
    the rest: that it is ours, of our schema, writable)."""

    def convert(self, value: Any) -> Path:
        path = Path(value)
        problem = _existing_problem(path)
        if problem is not None:
            self.refuse(f"{problem}, not a results database")
        return path


class OutputDirectory(_Checked):
    """A directory to write into: an existing directory, or a path whose nearest existing
    ancestor is one (it is created)."""

    def convert(self, value: Any) -> Path:
        path = Path(value)
        if path.exists() and not path.is_dir():
            self.refuse(f"{path} exists and is not a directory")
        ancestor = path
        while not ancestor.exists() and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        if ancestor.exists() and not ancestor.is_dir():
            self.refuse(f"cannot create {path}: {ancestor} is not a directory")
        return path


class OutputFile(_Checked):
    """A file to write, ending in ``suffix``, in an existing directory; an existing file at the
    path must be a regular file (it is replaced)."""

    def __init__(self, suffix: str):
        self.suffix = suffix

    def convert(self, value: Any) -> Path:
        path = Path(value)
        if path.suffix.lower() != self.suffix:
            self.refuse(f"expected a file name ending in {self.suffix}, got {_shown(str(path))}")
        try:
            mode = path.stat().st_mode
        except FileNotFoundError:
            mode = None
        except OSError as exc:
            self.refuse(f"cannot use {path} ({exc.strerror or exc})")
        if mode is not None and not Path(path).is_file():
            self.refuse(f"{path} is {file_kind(mode)}")
        parent = path.parent if str(path.parent) else Path(".")
        if not parent.is_dir():
            self.refuse(f"directory {parent} does not exist")
        return path


class OneOf(_Checked):
    """One of a fixed list of names."""

    def __init__(self, choices):
        self.choices = list(choices)

    def convert(self, value: Any) -> str:
        if value not in self.choices:
            self.refuse(f"expected {' or '.join(self.choices) if len(self.choices) < 3 else 'one of ' + ', '.join(self.choices)}, "
                        f"got {_shown(value)}")
        return value


class Assignment(_Checked):
    """``NAME=VALUE`` (the value is checked by the parameter set it sets)."""

    def convert(self, value: Any) -> str:
        text = str(value)
        name, sep, _ = text.partition("=")
        if not sep or not name.strip():
            self.refuse(f"expected NAME=VALUE, got {_shown(text)}")
        return text


_HOST = re.compile(r"[A-Za-z0-9_.:\[\]-]{1,253}")


class SchedulerAddress(_Checked):
    """``local``, or a Dask scheduler's address ``tcp://HOST:PORT``."""

    def convert(self, value: Any) -> str:
        text = str(value)
        if text == "local":
            return text
        match = re.fullmatch(r"tcp://(.+):([0-9]{1,5})", text)
        if match is None or not _HOST.fullmatch(match.group(1)) or not 1 <= int(match.group(2)) <= 65535:
            self.refuse(f"expected tcp://HOST:PORT (port 1-65535) or 'local', got {_shown(text)}")
        return text


class Interface(_Checked):
    """A network interface to listen on: a host name or an IP address."""

    def convert(self, value: Any) -> str:
        text = str(value)
        if not _HOST.fullmatch(text):
            self.refuse(f"expected a host name or an IP address, got {_shown(text)}")
        return text


def _shown(value: Any) -> str:
    """A value as a message shows it: quoted, and cut short (a message stays one readable line)."""
    text = repr(str(value))
    return text if len(text) <= 60 else text[:57] + "..."


SEED = Integer(0, MAX_SEED, "a seed")
NOISE = Number(0.0, what="a noise level w")
DISTANCE = DistanceRange()
WORKERS = Integer(1, MAX_WORKERS, "a positive integer")
PROGRAM = NameOrFile("program file", "a reference strategy", strategies.names)
STORE = StorePath()
CONFIG = InputFile("config file")
EXPERIMENT = NameOrFile("experiment file", "a preset", _preset_names)
DIRECTORY = OutputDirectory()
PNG = OutputFile(".png")
ASSIGNMENT = Assignment()
SCHEDULER = SchedulerAddress()
INTERFACE = Interface()


def count(most: int) -> Integer:
    """A positive count of at most ``most``."""
    return Integer(1, most, "a positive integer")
