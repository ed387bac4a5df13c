"""Tuned baselines: parametric strategy families written in the agent language.

Each family is a grid of programs; each is tuned by exhaustive search (every program evaluated
on the training pairs with the compiled evaluator, best mean fitness wins, ties to the first in
grid order) and the winner is scored on the test pairs.

* ``periodic(s, t)``: face the goal; repeat: read, stop if the reading ≤ t, move s;
* ``PR(c, t, R)``: face the goal; up to R times: read, stop if ≤ t, move c·⌊reading⌋;
* ``DPR(c, b, t, R)``: as PR, plus a fixed move b after every reading;
* ``blind(m)``: face the goal, move m, stop;
* ``blind-then-PR(m, c, t, R)``: a blind approach of m, then PR(c, t, R);
* ``check(m, s, R)``: face the goal, move m; up to R times: look 45° aside, stop if the obstacle
  is seen there at all (a reading below 10), look back, move s. On the goal's normal a diagonal ray
  meets the obstacle only within half its size of the face, and seen / not seen does not depend on
  the noise, so this family is the noise-free rival of PR at short range (docs/calibration.md).

Distances are in MOVEs of one step (0.1 by default); thresholds t ∈ {0, 0.1, …}.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..language import GenomeBatch, format_program, parse_program
from ..sim import DEFAULT_PARAMS, SimParams, Trials, evaluate

FAMILIES = ("periodic", "PR", "DPR", "blind", "blind-then-PR", "check")
# Families that only read straight ahead at the goal: the one-dimensional reduction the Bayes policy
# is optimal for. ``check`` looks aside, outside it, and can beat the Bayes policy (docs/yardsticks.md).
ONE_DIMENSIONAL_FAMILIES = ("periodic", "PR", "DPR", "blind", "blind-then-PR")


def _factors(n: int, limit: int) -> list[int] | None:
    """n as a product of at most three factors in 2..limit (None if impossible)."""
    if n == 1:
        return []
    for a in range(min(limit, n), 1, -1):
        if n % a == 0:
            rest = n // a
            if rest == 1:
                return [a]
            for b in range(min(limit, rest), 1, -1):
                if rest % b == 0 and rest // b <= limit:
                    return [a, b] + ([rest // b] if rest // b > 1 else [])
    return None


def moves(n: int, limit: int = 10) -> list[str]:
    """Commands that make exactly n MOVEs; they must end their segment (loops run to its end)."""
    if n <= 0:
        return []
    for extra in range(n):
        factors = _factors(n - extra, limit)
        if factors is not None:
            return ["MOVE"] * extra + [f"LOOP {f} TIMES" for f in factors] + ["MOVE"]
    return ["MOVE"] * n


def _repeat(times: int) -> list[str]:
    """Loop headers that repeat the rest of the segment ``times`` times (at most 1000)."""
    factors = _factors(times, 10)
    if factors is None:  # a prime above 10: repeat one time more
        return _repeat(times + 1)
    return [f"LOOP {f} TIMES" for f in factors]


def _threshold(t_steps: int) -> str:
    return f"IF EVA 3 <= {t_steps / 10:.1f} THEN STOP"


@dataclass(frozen=True)
class Candidate:
    family: str
    parameters: dict[str, float]
    text: str


def _program(lines: Iterable[str]) -> str:
    return "MAIN:\n" + "".join(f"  {line}\n" for line in lines)


def periodic(s: int, t: int, readings: int) -> Candidate:
    text = _program(["SETCOURSEGOAL", *_repeat(readings), "MONITOR EVA 3", _threshold(t), *moves(s)])
    return Candidate("periodic", {"s": s, "t": t / 10, "readings": readings}, text)


def proportional(k: int, t: int, readings: int, fixed: int = 0, blind: int = 0) -> Candidate:
    lines = ["SETCOURSEGOAL", *(["MOVE"] * blind), *_repeat(readings), "MONITOR EVA 3", _threshold(t),
             *(["MOVE"] * fixed), "LOOP EVA 3 TIMES", *([f"LOOP {k} TIMES"] if k > 1 else []), "MOVE"]
    family = "blind-then-PR" if blind else "DPR" if fixed else "PR"
    parameters = {"c": k / 10, "t": t / 10, "readings": readings}
    if fixed:
        parameters["b"] = fixed / 10
    if blind:
        parameters["m"] = blind / 10
    return Candidate(family, parameters, _program(lines))


def check(s: int, readings: int, blind: int = 0) -> Candidate:
    lines = ["SETCOURSEGOAL", *(["MOVE"] * blind), *_repeat(readings), "TURNLEFT", "MONITOR EVA 3",
             "IF EVA 3 <= 10.0 THEN STOP", "TURNRIGHT", *moves(s)]
    return Candidate("check", {"m": blind / 10, "s": s / 10, "readings": readings}, _program(lines))


def blind(m: int) -> Candidate:
    return Candidate("blind", {"m": m / 10}, _program(["SETCOURSEGOAL", *moves(m)]) if m else _program(["SETCOURSEGOAL"]))


def family_grid(family: str, distance: tuple[float, float], step: float = 0.1) -> list[Candidate]:
    """Every program of ``family`` worth trying for start distances in ``distance``."""
    lo, hi = distance
    reach = int(np.ceil(hi / step))
    thresholds = range(0, 31, 2)
    if family == "periodic":
        sizes = sorted(set(range(1, 31)) | set(range(35, 101, 5)))
        return [periodic(s, t, min(1000, int(np.ceil(reach / s)) + 2)) for s in sizes for t in thresholds]
    if family == "PR":
        return [proportional(k, t, r) for k in range(1, 11) for t in range(0, 31) for r in (1, 2, 3, 4, 5, 6, 8, 10, 15, 20)]
    if family == "DPR":
        return [proportional(k, t, r, fixed=b) for k in range(1, 11) for b in range(1, 11) for t in thresholds
                for r in (5, 10, 20)]
    if family == "blind":
        return [blind(m) for m in range(0, reach + 1)]
    if family == "blind-then-PR":
        lengths = range(5, int(np.floor(lo / step)) + 1, 5)
        return [proportional(k, t, r, blind=m) for m in lengths for k in range(1, 11)
                for t in range(0, 21, 2) for r in (5, 10)]
    if family == "check":
        lengths = range(0, int(np.floor(lo / step)) + 1, 5)
        return [check(s, min(1000, int(np.ceil((reach - m) / s)) + 2), m) for m in lengths for s in range(1, 11)]
    raise ValueError(f"unknown baseline family {family!r} (known: {', '.join(FAMILIES)})")


@dataclass(frozen=True)
class TunedBaseline:
    family: str
    parameters: dict[str, float]
    program: str  # canonical text
    train_fitness: float
    test_fitness: float
    candidates: int


def tune(family: str, train: Trials, test: Trials, params: SimParams = DEFAULT_PARAMS,
         distance: tuple[float, float] | None = None, threads: int | None = None) -> TunedBaseline | None:
    """The best program of ``family`` on ``train``, scored on ``test`` (None: an empty grid)."""
    if distance is None:
        distance = (float(train.pairs.start_distance.min()), float(train.pairs.start_distance.max()))
    grid = family_grid(family, distance, params.step_length)
    if not grid:
        return None
    genomes = [parse_program(c.text, source=f"{family} baseline", language=params.language) for c in grid]
    fitness = evaluate(GenomeBatch.from_genomes(genomes), train, params, threads).fitness
    best = int(np.argmax(fitness))  # argmax: ties go to the first in grid order
    test_fitness = float(evaluate(genomes[best], test, params, threads).fitness[0])
    return TunedBaseline(family, grid[best].parameters, format_program(genomes[best], params.language),
                         float(fitness[best]), test_fitness, len(grid))


def tune_all(train: Trials, test: Trials, params: SimParams = DEFAULT_PARAMS,
             distance: tuple[float, float] | None = None, threads: int | None = None) -> list[TunedBaseline]:
    out = []
    for family in FAMILIES:
        tuned = tune(family, train, test, params, distance, threads)
        if tuned is not None:
            out.append(tuned)
    return out
