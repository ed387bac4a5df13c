"""Experiment files: a grid of conditions (noise levels × distance ranges) × seeds per cell.

An experiment file is TOML::

    [experiment]
    name = "paper"                       # default: the file name without .toml
    description = "..."
    noise = [0.0, 0.2, 1.0, 3.0, 5.0]    # sensor noise levels w
    distances = ["1-4", "2-10", "15-18"] # start distance ranges ("LO-HI" or [LO, HI])
    seeds = 10                           # runs per cell
    seed = 1993                          # experiment seed: every run seed derives from it
    test_pairs = 30                      # retest pairs per cell
    ga_settings = "polished"             # the default; or any named setting ("confirmed", "raced-dup", "raced", "paper-literal", …): the base of the [ga] overrides
    model = "default"                    # or "small-obstacle": the base of the [sim] overrides

    [ga]       # any GAParams field (docs/evolution.md); the rest keep the base settings' values
    [sim]      # any SimParams field (docs/model.md)

Seeds. A cell's run r has the seed ``SeedSequence([seed, w, lo, hi, r])`` (numbers as
millionths), and the cell's test pairs the seed ``SeedSequence([seed, TEST, w, lo, hi])``: runs of
different cells never share training pairs or noise, all runs of a cell are tested on the same
pairs, and ``monitorgp evolve --seed <run seed> --test-seed <cell test seed>`` repeats any run.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..config import ConfigError, build, to_dict
from ..evolve import DEFAULT_GA, DEFAULT_SETTING, GA_SETTINGS, GAParams, build_params, stored_params
from ..files import FileInputError, read_text
from ..sim import (
    DEFAULT_PARAMS,
    MAX_SEED,
    MODELS,
    STORED_BASE,
    Condition,
    SimParams,
    max_distance,
    noise_problem,
)
from .runs import RunSpec
from .store import Store, StoreError

_TEST_DOMAIN = 7
#: The most runs one experiment may define: every run is registered in the store up front.
MAX_RUNS = 100_000
_EXPERIMENT_FIELDS = ("name", "description", "noise", "distances", "seeds", "seed", "test_pairs", "ga_settings",
                      "model")
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


def _millionths(value: float) -> int:
    return int(round(value * 1_000_000))


@dataclass(frozen=True)
class Cell:
    index: int
    condition: Condition

    @property
    def label(self) -> str:
        return self.condition.label()


@dataclass(frozen=True)
class Experiment:
    name: str
    noise_levels: tuple[float, ...]
    distance_ranges: tuple[tuple[float, float], ...]
    seeds_per_cell: int = 10
    seed: int = 1993
    ga: GAParams = DEFAULT_GA
    sim: SimParams = DEFAULT_PARAMS
    description: str = ""
    source: str = field(default="", compare=False)

    def cells(self) -> list[Cell]:
        """Cells in row order: distance range major, noise level minor (the paper's Table 1)."""
        out = []
        for distance in self.distance_ranges:
            for noise in self.noise_levels:
                out.append(Cell(len(out), Condition(noise, distance)))
        return out

    def run_seed(self, cell: Cell, replicate: int) -> int:
        w, (lo, hi) = cell.condition.noise, cell.condition.distance
        entropy = [self.seed, _millionths(w), _millionths(lo), _millionths(hi), replicate]
        return int(np.random.SeedSequence(entropy).generate_state(1)[0])

    def test_seed(self, cell: Cell) -> int:
        w, (lo, hi) = cell.condition.noise, cell.condition.distance
        entropy = [self.seed, _TEST_DOMAIN, _millionths(w), _millionths(lo), _millionths(hi)]
        return int(np.random.SeedSequence(entropy).generate_state(1)[0])

    def run_spec(self, cell: Cell, replicate: int) -> RunSpec:
        return RunSpec(cell.condition, self.run_seed(cell, replicate), self.ga, self.sim, self.test_seed(cell))

    def runs(self) -> list[tuple[Cell, int, RunSpec]]:
        return [(cell, r, self.run_spec(cell, r)) for cell in self.cells() for r in range(self.seeds_per_cell)]

    def definition(self) -> dict[str, Any]:
        """Everything that determines the results (the description and file name do not)."""
        return {
            "name": self.name,
            "noise": list(self.noise_levels),
            "distances": [list(d) for d in self.distance_ranges],
            "seeds": self.seeds_per_cell,
            "seed": self.seed,
            "ga": to_dict(self.ga),
            "sim": to_dict(self.sim),
        }


def experiment_from_definition(definition: dict[str, Any], description: str = "") -> Experiment:
    """The experiment a store recorded (the inverse of :meth:`Experiment.definition`)."""
    return Experiment(
        name=definition["name"],
        noise_levels=tuple(definition["noise"]),
        distance_ranges=tuple(tuple(d) for d in definition["distances"]),
        seeds_per_cell=definition["seeds"],
        seed=definition["seed"],
        # Fields a store lacks were added after it was written; the stored base holds the values
        # that reproduce the behaviour from before they existed (evolve.params.TABLE).
        ga=stored_params(definition["ga"]),
        # Likewise for the model: STORED_BASE is the model stores were written with before a field existed.
        sim=build(SimParams, definition["sim"], "stored [sim]", STORED_BASE),
        description=description,
    )


def stored_experiment(store: Store, entry: dict[str, Any]) -> Experiment:
    """The experiment of one of ``store.experiments()``: StoreError naming the store and the
    experiment if this version cannot read its definition (a lever since removed, say)."""
    try:
        return experiment_from_definition(entry["definition"], entry["description"])
    except ConfigError as exc:
        raise StoreError(f"{store.path}: experiment {entry['name']!r}: {exc}") from None


# ----------------------------------------------------------------------------- loading


def _fail(where: str, message: str) -> ConfigError:
    return ConfigError(f"{where}: {message}")


def _distance(value: Any, where: str) -> tuple[float, float]:
    if isinstance(value, str):
        match = re.fullmatch(r"\s*([0-9.eE+]+)\s*-\s*([0-9.eE+]+)\s*", value)
        if match is None:
            raise _fail(where, f"expected \"LO-HI\" or [LO, HI], got {value!r}")
        try:
            lo, hi = float(match.group(1)), float(match.group(2))
        except ValueError:
            raise _fail(where, f"expected \"LO-HI\" or [LO, HI], got {value!r}") from None
    elif isinstance(value, list) and len(value) == 2 and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in value
    ):
        if not (_finite(value[0]) and _finite(value[1])):
            raise _fail(where, f"distances must be positive numbers, got {value!r}")
        lo, hi = float(value[0]), float(value[1])
    else:
        raise _fail(where, f"expected \"LO-HI\" or [LO, HI], got {value!r}")
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo <= 0:
        raise _fail(where, f"distances must be positive numbers, got {value!r}")
    if lo > hi:
        raise _fail(where, f"LO must not exceed HI, got {value!r}")
    return lo, hi


def _finite(value: int | float) -> bool:
    """A finite number (an integer too large for a float is not)."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _positive_int(value: Any, where: str, least: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise _fail(where, f"expected an integer of at least {least}, got {value!r}")
    return value


def experiment_from_dict(data: dict[str, Any], source: str, default_name: str,
                         model: str | None = None) -> Experiment:
    """Validate a parsed experiment file; every mistake names the file and the field.

    ``model`` (``--model``) replaces the file's ``model``: the base its [sim] table changes.
    """
    unknown = sorted(set(data) - {"experiment", "ga", "sim"})
    if unknown:
        raise _fail(source, f"unknown table [{unknown[0]}] (expected [experiment], [ga], [sim])")
    section = data.get("experiment")
    if not isinstance(section, dict):
        raise _fail(source, "missing [experiment] table")
    where = f"{source} [experiment]"
    for key in section:
        if key not in _EXPERIMENT_FIELDS:
            raise _fail(where, f"unknown field {key!r} (expected one of: {', '.join(_EXPERIMENT_FIELDS)})")
    name = section.get("name", default_name)
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise _fail(f"{where}.name", f"expected letters, digits, '.', '_' or '-', got {name!r}")
    description = section.get("description", "")
    if not isinstance(description, str):
        raise _fail(f"{where}.description", f"expected a string, got {description!r}")
    for key in ("noise", "distances"):
        if key not in section:
            raise _fail(where, f"missing field {key!r}")
    noise = section["noise"]
    if not isinstance(noise, list) or not noise or not all(
        isinstance(w, int | float) and not isinstance(w, bool) and _finite(w) and w >= 0 for w in noise
    ):
        raise _fail(f"{where}.noise", f"expected a non-empty list of non-negative numbers, got {noise!r}")
    distances = section["distances"]
    if not isinstance(distances, list) or not distances:
        raise _fail(f"{where}.distances", f"expected a non-empty list of ranges, got {distances!r}")
    ranges = tuple(_distance(d, f"{where}.distances[{i}]") for i, d in enumerate(distances))
    if len(set(noise)) != len(noise) or len(set(ranges)) != len(ranges):
        raise _fail(where, "noise levels and distance ranges must not repeat")
    seeds = _positive_int(section.get("seeds", 10), f"{where}.seeds")
    if seeds * len(noise) * len(ranges) > MAX_RUNS:
        raise _fail(where, f"at most {MAX_RUNS} runs (noise levels × distance ranges × seeds), got "
                           f"{len(noise)} × {len(ranges)} × {seeds}")
    seed = section.get("seed", 1993)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise _fail(f"{where}.seed", f"expected an integer from 0 to {MAX_SEED}, got {seed!r}")
    ga_values = dict(data.get("ga", {})) if isinstance(data.get("ga", {}), dict) else None
    if ga_values is None:
        raise _fail(source, "[ga] must be a table")
    if "test_pairs" in section:
        ga_values["test_pairs"] = _positive_int(section["test_pairs"], f"{where}.test_pairs")
    sim_values = data.get("sim", {})
    if not isinstance(sim_values, dict):
        raise _fail(source, "[sim] must be a table")
    settings = section.get("ga_settings", DEFAULT_SETTING)
    if settings not in GA_SETTINGS:
        raise _fail(f"{where}.ga_settings", f"expected one of {', '.join(map(repr, GA_SETTINGS))}, got {settings!r}")
    ga = build_params(ga_values, f"{source} [ga]", GA_SETTINGS[settings])
    if model is None:
        model = section.get("model", "default")
        if model not in MODELS:
            raise _fail(f"{where}.model", f"expected one of {', '.join(map(repr, MODELS))}, got {model!r}")
    elif model not in MODELS:
        raise ConfigError(f"--model: expected one of {', '.join(MODELS)}, got {model!r}")
    sim = build(SimParams, sim_values, f"{source} [sim]", MODELS[model])
    try:
        ga.check_fits(sim)
    except ValueError as exc:
        raise _fail(source, str(exc)) from None
    # Within what the model can mean (docs/model.md): a level or a range beyond it is refused
    # here, naming the field, rather than when the first run draws its trials.
    for i, w in enumerate(noise):
        problem = noise_problem(w, sim)
        if problem is not None:
            raise _fail(f"{where}.noise[{i}]", problem)
    for i, (_, hi) in enumerate(ranges):
        if hi > max_distance(sim):
            raise _fail(f"{where}.distances[{i}]", f"distances must be at most {max_distance(sim):g} (the sensor's "
                                                   f"range), got {hi:g}")
    return Experiment(
        name=name, noise_levels=tuple(float(w) for w in noise), distance_ranges=ranges,
        seeds_per_cell=seeds, seed=seed, ga=ga, sim=sim, description=description, source=source,
    )


def load_experiment(path: str | Path, model: str | None = None) -> Experiment:
    path = Path(path)
    try:
        text = read_text(path, "experiment file")
    except FileInputError as exc:
        raise ConfigError(str(exc)) from None
    return parse_experiment(text, str(path), path.stem, model)


def parse_experiment(data: bytes | str, source: str, default_name: str, model: str | None = None) -> Experiment:
    try:
        text = data.decode("utf-8") if isinstance(data, bytes) else data
        parsed = tomllib.loads(text)
    except UnicodeDecodeError:
        raise ConfigError(f"{source}: not a text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: invalid TOML ({exc})") from None
    return experiment_from_dict(parsed, source, default_name, model)


def preset_names() -> list[str]:
    folder = resources.files(__package__).joinpath("presets")
    return sorted(e.name[:-5] for e in folder.iterdir() if e.name.endswith(".toml"))


def load_preset(name: str, model: str | None = None) -> Experiment:
    if name not in preset_names():
        raise ConfigError(f"no preset named {name!r} (presets: {', '.join(preset_names())})")
    data = resources.files(__package__).joinpath("presets", f"{name}.toml").read_bytes()
    return parse_experiment(data, f"preset {name}", name, model)


def resolve(spec: str, model: str | None = None) -> Experiment:
    """A preset name or the path of an experiment file; ``model`` replaces the file's model."""
    if spec in preset_names() and not Path(spec).exists():
        return load_preset(spec, model)
    return load_experiment(spec, model)
