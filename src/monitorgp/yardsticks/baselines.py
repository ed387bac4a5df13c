"""Tuned baselines: parametric strategy families written in the agent language.

Each family is a grid of programs; each is tuned by exhaustive search (every program evaluated
on the training pairs with the compiled evaluator, best mean fitness wins, ties to the first in
grid order) and the winner is scored on the test pairs.

* ``periodic(s, t)``: face the goal; repeat: read, stop if the reading ≤ t, move s;
* ``PR(c, t, R)``: face the goal; up to R times: read, stop if ≤ t, move c·⌊reading⌋;
* ``DPR(c, b, t, R)``: as PR, plus a fixed move b after every reading;
* ``PR²(t, R, b, m)``: a blind approach of m; up to R times: read, stop if ≤ t, move b, then
  0.1·⌊reading⌋² (nested ``LOOP EVA 3``);
* ``blind(m)``: face the goal, move m, stop;
* ``blind-then-PR(m, c, t, R)``: a blind approach of m, then PR(c, t, R);
* ``looped-blind-then-PR(m, c, t, R)``: blind-then-PR with its blind approach in the EVA 3
  handler, which a first reading runs: at the end of the handler's segment the approach is a few
  loops whatever its length (``moves``), where in the main program it takes one MOVE a step, so
  a 30-command genome can hold an approach of any length before a reduction, at the price of one
  reading. Evolution finds this form at 3–8 and 4–10;
* ``beside-then-PR(m, side, c, b)``: a blind approach of m, one reading, a step of ``side`` to the
  left, then b + c·⌊reading⌋ parallel to the normal: an overshoot passes beside the obstacle
  instead of hitting it (the paper's "passes beside, monitors once" cells);
* ``pass-beside(side, L)``: no reading; step ``side`` to the left and move L parallel to the normal;
* ``check(m, s, a)``: face the goal, move m; then repeatedly: look 45° aside, stop if the obstacle
  is seen there at all (a reading below 10), look back, move s. With a ≠ 0 the EVA 3 handler moves
  a further a towards the goal when the obstacle first comes into view, then the main program
  stops: dead reckoning from the moment of sight. A diagonal ray from the goal's normal meets the
  obstacle only when the robot is closer to the face than the goal is to the face's edge on that
  side, and seen / not seen does not depend on the noise, so this family is the noise-free rival
  of the reductions (docs/model.md);
* ``check-then-PR(m, s, c, t, b)``: look aside as ``check`` does, but when the obstacle comes into
  view the EVA 3 handler turns to the goal and runs PR(c, t) with a fixed move b: it reads straight
  ahead, and since each reading changes EVA 3 the handler runs again after it returns, until the
  reading is ≤ t. Sight ends the approach; the reading then sets the last moves.

Distances are in MOVEs of one step (0.1 by default); thresholds t ∈ {0, 0.1, …}. The reductions
(PR, DPR, PR², blind-then-PR) also come without a threshold (no ``t`` among their parameters):
they never stop on a reading, and a reading at or below zero moves nothing, so the R readings end
them. That saves the IF's command — at moderate noise and short range a blind approach then fits
three or four MOVEs further — and spares the early stop a reading below t makes when the noise is
large beside it. The blind-then-PR family's blind approach comes in single steps (in 1/30 of the
shortest start at longer range), since the best approach there stops just short of the nearest
start and each step is worth a few points.

A family's winner is its best program on the training pairs; which family is best is then
decided on other pairs (``choosing``), where a grid's size buys it no luck: the best of ten
thousand programs on 150 pairs is flattered more than the best of a hundred.

Each grid lists its programs of an earlier version first, in their order, and the programs added
since after them: ties still go to the earlier program, and the earlier grid is a prefix of today's.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from ..language import GenomeBatch, format_program, parse_program
from ..sim import DEFAULT_PARAMS, SimParams, Trials, evaluate, mean_fitness

FAMILIES = ("periodic", "PR", "DPR", "PR²", "blind", "blind-then-PR", "beside-then-PR", "check-then-PR", "pass-beside",
            "check", "looped-blind-then-PR")
#: Stream of the pairs on which the tuned families are compared (drawn from the training seed).
CHOICE_STREAM = 5
# Families that only read straight ahead at the goal and move on its normal: the one-dimensional
# reduction the Bayes policy is optimal for. The others look aside (check) or step aside
# (beside-then-PR, pass-beside), outside it, and can beat the Bayes policy (docs/yardsticks.md).
ONE_DIMENSIONAL_FAMILIES = ("periodic", "PR", "DPR", "PR²", "blind", "blind-then-PR", "looped-blind-then-PR")
#: Families whose path runs beside the obstacle (the paper's "passes beside").
BESIDE_FAMILIES = ("beside-then-PR", "pass-beside")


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


def _threshold(t_steps: int | None) -> list[str]:
    """The stop on a reading at or below t (none for ``None``: the reduction never stops early)."""
    return [] if t_steps is None else [f"IF EVA 3 <= {t_steps / 10:.1f} THEN STOP"]


def _threshold_parameter(t_steps: int | None) -> dict[str, float]:
    return {} if t_steps is None else {"t": t_steps / 10}


@dataclass(frozen=True)
class Candidate:
    family: str
    parameters: dict[str, float]
    text: str


def _program(lines: Iterable[str]) -> str:
    return "MAIN:\n" + "".join(f"  {line}\n" for line in lines)


def periodic(s: int, t: int, readings: int) -> Candidate:
    text = _program(["SETCOURSEGOAL", *_repeat(readings), "MONITOR EVA 3", *_threshold(t), *moves(s)])
    return Candidate("periodic", {"s": s, "t": t / 10, "readings": readings}, text)


def proportional(k: int, t: int | None, readings: int, fixed: int = 0, blind: int = 0) -> Candidate:
    lines = ["SETCOURSEGOAL", *(["MOVE"] * blind), *_repeat(readings), "MONITOR EVA 3", *_threshold(t),
             *(["MOVE"] * fixed), "LOOP EVA 3 TIMES", *([f"LOOP {k} TIMES"] if k > 1 else []), "MOVE"]
    family = "blind-then-PR" if blind else "DPR" if fixed else "PR"
    parameters = {"c": k / 10, **_threshold_parameter(t), "readings": readings}
    if fixed:
        parameters["b"] = fixed / 10
    if blind:
        parameters["m"] = blind / 10
    return Candidate(family, parameters, _program(lines))


def squared(t: int | None, readings: int, fixed: int = 0, blind: int = 0) -> Candidate:
    lines = ["SETCOURSEGOAL", *(["MOVE"] * blind), *_repeat(readings), "MONITOR EVA 3", *_threshold(t),
             *(["MOVE"] * fixed), "LOOP EVA 3 TIMES", "LOOP EVA 3 TIMES", "MOVE"]
    return Candidate("PR²", {**_threshold_parameter(t), "readings": readings, "b": fixed / 10, "m": blind / 10},
                     _program(lines))


def looped_blind_then_pr(blind: int, k: int, t: int | None, readings: int) -> Candidate:
    """A first reading, served by the EVA 3 handler: the blind approach of ``blind`` steps, written
    as loops at the end of the handler's segment; then PR(c, t, R) without the handler."""
    main = ["SETCOURSEGOAL", "ENABLE EVA 3", "MONITOR EVA 3", "DISABLE EVA 3", *_repeat(readings), "MONITOR EVA 3",
            *_threshold(t), "LOOP EVA 3 TIMES", *([f"LOOP {k} TIMES"] if k > 1 else []), "MOVE"]
    parameters = {"m": blind / 10, "c": k / 10, **_threshold_parameter(t), "readings": readings}
    return Candidate("looped-blind-then-PR", parameters, _program(main) + _handler(moves(blind)))


def _step_left(side: int) -> list[str]:
    """Turn 90° left, move ``side`` steps, turn back: a sideways step that keeps the heading."""
    return ["TURNLEFT", "TURNLEFT", *(["MOVE"] * side), "TURNRIGHT", "TURNRIGHT"] if side else []


def beside_then_pr(side: int, k: int, fixed: int = 0, blind: int = 0) -> Candidate:
    lines = ["SETCOURSEGOAL", *(["MOVE"] * blind), "MONITOR EVA 3", *_step_left(side), *(["MOVE"] * fixed),
             "LOOP EVA 3 TIMES", *([f"LOOP {k} TIMES"] if k > 1 else []), "MOVE"]
    return Candidate("beside-then-PR", {"m": blind / 10, "side": side / 10, "c": k / 10, "b": fixed / 10},
                     _program(lines))


def pass_beside(side: int, length: int) -> Candidate:
    lines = ["SETCOURSEGOAL", *_step_left(side), *moves(length)]
    return Candidate("pass-beside", {"side": side / 10, "L": length / 10}, _program(lines))


def _look_aside(both_sides: bool, stop_on_sight: bool, enable: bool) -> list[str]:
    """Turn 45° left, read (and stop if the obstacle is seen), turn back; optionally the right side too.

    ``enable`` puts ENABLE EVA 3 after the first reading: that reading (nothing read before it) is
    never served, so the EVA 3 handler runs only when the obstacle comes into view after having
    been out of view.
    """
    stop = ["IF EVA 3 <= 10.0 THEN STOP"] if stop_on_sight else []
    look = ["TURNLEFT", "MONITOR EVA 3", *stop, *(["ENABLE EVA 3"] if enable else []), "TURNRIGHT"]
    if both_sides:
        look += ["TURNRIGHT", "MONITOR EVA 3", *stop, "TURNLEFT"]
    return look


def _handler(lines: list[str]) -> str:
    return "EVA 3 HANDLER:\n" + "".join(f"  {line}\n" for line in lines)


def check(s: int, readings: int, blind: int = 0, after: int = 0, both_sides: bool = False) -> Candidate:
    look = _look_aside(both_sides, stop_on_sight=True, enable=bool(after))
    text = _program(["SETCOURSEGOAL", *(["MOVE"] * blind), *_repeat(readings), *look, *moves(s)])
    if after:  # the handler runs right after the MONITOR, still looking aside; the IF then stops
        text += _handler(["SETCOURSEGOAL", *moves(after)])
    parameters = {"m": blind / 10, "s": s / 10, "a": after / 10, "sides": 2 if both_sides else 1,
                  "readings": readings}
    return Candidate("check", parameters, text)


def check_then_pr(s: int, readings: int, k: int, t: int, fixed: int = 0, blind: int = 0,
                  both_sides: bool = False) -> Candidate:
    look = _look_aside(both_sides, stop_on_sight=False, enable=True)
    text = _program(["SETCOURSEGOAL", *(["MOVE"] * blind), *_repeat(readings), *look, *moves(s)])
    text += _handler(["SETCOURSEGOAL", "MONITOR EVA 3", *_threshold(t), *(["MOVE"] * fixed), "LOOP EVA 3 TIMES",
                      *([f"LOOP {k} TIMES"] if k > 1 else []), "MOVE"])
    parameters = {"m": blind / 10, "s": s / 10, "c": k / 10, "t": t / 10, "b": fixed / 10,
                  "sides": 2 if both_sides else 1, "readings": readings}
    return Candidate("check-then-PR", parameters, text)


def blind(m: int) -> Candidate:
    return Candidate("blind", {"m": m / 10}, _program(["SETCOURSEGOAL", *moves(m)]) if m else _program(["SETCOURSEGOAL"]))


def family_grid(family: str, distance: tuple[float, float], params: SimParams = DEFAULT_PARAMS) -> list[Candidate]:
    """Every program of ``family`` worth trying for start distances in ``distance``."""
    lo, hi = distance
    step = params.step_length
    reach = int(np.ceil(hi / step))
    half = int(round(params.obstacle_size / 2 / step))  # half the obstacle, in steps
    shortest = int(np.floor(lo / step))  # the nearest start, in steps
    approaches = range(0, shortest + 1, max(5, shortest // 6))
    fine_step = max(1, shortest // 30)  # blind approaches in single steps, in 30 steps beyond 3
    thresholds = range(0, 31, 2)
    if family == "periodic":
        sizes = sorted(set(range(1, 31)) | set(range(35, 101, 5)))
        return [periodic(s, t, min(1000, int(np.ceil(reach / s)) + 2)) for s in sizes for t in thresholds]
    if family == "PR":
        counts = (1, 2, 3, 4, 5, 6, 8, 10, 15, 20)
        return [proportional(k, t, r) for k in range(1, 11) for t in range(0, 31) for r in counts] + \
            [proportional(k, None, r) for k in range(1, 11) for r in counts]
    if family == "DPR":
        return [proportional(k, t, r, fixed=b) for k in range(1, 11) for b in range(1, 11) for t in thresholds
                for r in (5, 10, 20)] + \
            [proportional(k, None, r, fixed=b) for k in range(1, 11) for b in range(1, 11) for r in (5, 10, 20)]
    if family == "PR²":
        return [squared(t, r, b, m) for t in range(0, 31, 3) for r in (1, 2, 3, 5, 10) for b in (0, 2, 5)
                for m in approaches] + \
            [squared(None, r, b, m) for r in (1, 2, 3, 5, 10) for b in (0, 2, 5) for m in approaches]
    if family == "blind":
        return [blind(m) for m in range(0, reach + 1)]
    # A sideways step of more than ``clear`` passes the obstacle wherever the goal lies on its face.
    clear = int(np.ceil(half * (1 + params.goal_spread)))
    sides = sorted({*range(half + 1, clear + 4, max(1, (clear - half) // 4)), clear + 1})
    if family == "beside-then-PR":
        return [beside_then_pr(side, k, b, m) for side in sides for k in range(4, 11)
                for b in range(0, 11, 2) for m in approaches]
    if family == "pass-beside":
        lengths = range(0, reach + 2 * half + 1, max(1, reach // 60))
        return [pass_beside(side, n) for side in sorted({*range(1, clear + 8, max(1, clear // 10))}) for n in lengths]
    if family == "blind-then-PR":
        coarse = [proportional(k, t, r, blind=m) for m in range(5, shortest + 1, 5) for k in range(1, 11)
                  for t in range(0, 21, 2) for r in (5, 10)]
        fine = [proportional(k, t, r, blind=m) for m in range(1, shortest + 1, fine_step) for k in range(1, 11)
                for t in (None, *range(0, 21, 4)) for r in (3, 4, 5, 6, 8, 10)
                if not (m % 5 == 0 and r in (5, 10) and t is not None)]  # those the coarse part holds
        return coarse + fine
    if family == "looped-blind-then-PR":
        return [looped_blind_then_pr(m, k, t, r) for m in range(5, shortest + 1, fine_step)
                for k in range(1, 11) for t in (None, 0, 8, 16) for r in (3, 4, 5, 6, 8)]
    if family == "check":
        lengths = range(0, shortest + 1, 5)
        afters = sorted({0, *range(1, clear, max(1, clear // 12))})
        return [check(s, min(1000, int(np.ceil((reach - m) / s)) + 2), m, a, both) for m in lengths
                for s in range(1, 11) for a in afters for both in (False, True)]
    if family == "check-then-PR":
        return [check_then_pr(s, min(1000, int(np.ceil((reach - m) / s)) + 2), k, t, b, m, both)
                for m in approaches for s in (2, 4, 6, 8, 10) for both in (False, True) for k in (2, 4, 6, 8)
                for t in (0, 5, 10, 15, 20) for b in (0, 3)]
    raise ValueError(f"unknown baseline family {family!r} (known: {', '.join(FAMILIES)})")


@dataclass(frozen=True)
class TunedBaseline:
    family: str
    parameters: dict[str, float]
    program: str  # canonical text
    train_fitness: float
    test_fitness: float
    candidates: int
    # Mean fitness on pairs that did not tune it, on which the families are compared (None: tuned
    # without them, as stored before they were used; then the training fitness decides).
    choice_fitness: float | None = None

    @property
    def selection_fitness(self) -> float:
        """What a family is chosen by: its fitness on the choosing pairs, else on training."""
        return self.train_fitness if self.choice_fitness is None else self.choice_fitness


def tune(family: str, train: Trials, test: Trials, params: SimParams = DEFAULT_PARAMS,
         distance: tuple[float, float] | None = None, threads: int | None = None,
         max_commands: int | None = None, choosing: Trials | None = None) -> TunedBaseline | None:
    """The best program of ``family`` on ``train``, scored on ``test`` and on ``choosing`` if
    given (None: an empty grid).

    With ``max_commands`` only programs of at most that many commands compete: a GA genome of
    that length can express them. (A blind approach written out as MOVEs before a reading takes
    one command a step, since a loop runs to the end of its segment: most long-path variants of
    the families with a blind start do not fit in 30 commands.)
    """
    if distance is None:
        distance = (float(train.pairs.start_distance.min()), float(train.pairs.start_distance.max()))
    grid = _grid(family, (float(distance[0]), float(distance[1])), params.step_length, params.obstacle_size,
                 params.goal_spread, max_commands)
    genomes, batch = _genomes(family, tuple(c.text for c in grid), params.language)
    if not grid:
        return None
    fitness = mean_fitness(batch, train, params, threads)
    best = int(np.argmax(fitness))  # argmax: ties go to the first in grid order
    test_fitness = float(evaluate(genomes[best], test, params, threads).fitness[0])
    choice = None if choosing is None else float(evaluate(genomes[best], choosing, params, threads).fitness[0])
    return TunedBaseline(family, grid[best].parameters, format_program(genomes[best], params.language),
                         float(fitness[best]), test_fitness, len(grid), choice)


@lru_cache(maxsize=256)
def _grid(family: str, distance: tuple[float, float], step_length: float, obstacle_size: float, goal_spread: float,
          max_commands: int | None) -> tuple[Candidate, ...]:
    """:func:`family_grid`, without the candidates longer than ``max_commands``: a pure function of
    the model's geometry (not of its costs or noise), kept for the process."""
    geometry = replace(DEFAULT_PARAMS, step_length=step_length, obstacle_size=obstacle_size, goal_spread=goal_spread)
    grid = family_grid(family, distance, geometry)
    if max_commands is not None:
        # A candidate's text has one command a line besides its section headers (the families
        # write it so), so the longer ones are left out before they are assembled: most blind
        # starts at long range are.
        grid = [c for c in grid if c.text.count("\n") - c.text.count(":") <= max_commands]
    return tuple(grid)


@lru_cache(maxsize=64)
def _genomes(family: str, texts: tuple[str, ...], language) -> tuple[list, GenomeBatch | None]:
    """The parsed programs of a grid and their batch, kept for the process: every cell tunes the
    distance-free families (PR, DPR) on the same few thousand programs, and an atlas tunes each
    range at several costs, so most grids are parsed once per process, not once per cell."""
    genomes = [parse_program(text, source=f"{family} baseline", language=language) for text in texts]
    return genomes, (GenomeBatch.from_genomes(genomes) if genomes else None)


def tune_all(train: Trials, test: Trials, params: SimParams = DEFAULT_PARAMS,
             distance: tuple[float, float] | None = None, threads: int | None = None,
             max_commands: int | None = None, choosing: Trials | None = None) -> list[TunedBaseline]:
    out = []
    for family in FAMILIES:
        tuned = tune(family, train, test, params, distance, threads, max_commands, choosing)
        if tuned is not None:
            out.append(tuned)
    return out
