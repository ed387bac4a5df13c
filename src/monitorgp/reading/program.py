"""Program analysis: the effective program, and which moves depend on a reading.

Liveness is a least fixpoint over three facts — is some live command a ``MONITOR EVA 3`` (else
EVA 3 stays 0), a ``MOVE`` (else EVA 0 and 1 stay 0), an ``ENABLE EVA n`` — starting from the main
program and growing. Within a live segment, commands are live from its start up to

* an ``IF EVA n <= c THEN STOP`` that always fires (EVA 0/1 with c ≥ 1, EVA 2 with c ≥ 6, EVA 3
  with c ≥ 0 while EVA 3 is never read): nothing after it in the segment can run;
* a ``LOOP EVA n TIMES`` that never repeats (EVA 3 never read, or EVA 0/1 with no MOVE): its body,
  the rest of the segment, never runs.

A handler is live when a live ``ENABLE`` names it and its EVA can change. This over-approximates
what can run, so removing the rest never changes behaviour.

Two simplifications:

* ``exact`` removes dead code only: every trial runs the same commands in the same order, the same
  number of steps included;
* ``readable`` also removes commands with no effect but a step: NOP, ``LOOP 1 TIMES``, and
  ENABLE/DISABLE of an EVA without a live handler. It behaves identically except for the number of
  executed commands, so unless the step budget binds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..language import (
    DEFAULT_LANGUAGE,
    EVA_CONTACT,
    EVA_OBSTACLE_AHEAD,
    EVA_REACHED,
    HANDLER_EVAS,
    Genome,
    Language,
    Op,
    format_command,
    format_program,
)

MAIN = "main"


@dataclass(frozen=True)
class Command:
    index: int  # position in the genome
    op: Op
    a: int
    b: int
    segment: str | int  # "main" or the handler's EVA

    def text(self, language: Language = DEFAULT_LANGUAGE) -> str:
        return format_command(int(self.op), self.a, self.b, language)


@dataclass(frozen=True)
class Liveness:
    live: frozenset[int]  # genome positions that may execute
    live_handlers: frozenset[int]
    reads_range: bool  # a live MONITOR EVA 3 exists
    moves: bool  # a live MOVE exists


def _segments(genome: Genome) -> dict[str | int, list[Command]]:
    canon = genome.canonical()
    seg = canon.segments()
    out: dict[str | int, list[Command]] = {}
    bounds = [(MAIN, seg.main)] + [(eva, seg.handlers[eva]) for eva in HANDLER_EVAS]
    for name, (start, end) in bounds:
        out[name] = [Command(i, Op(int(canon.commands[i, 0])), int(canon.commands[i, 1]),
                             int(canon.commands[i, 2]), name) for i in range(start, end)]
    return out


def _always_stops(c: Command, reads_range: bool, language: Language) -> bool:
    if c.op != Op.IF_STOP:
        return False
    threshold = language.threshold(c.b)
    return (
        (c.a in (0, 1) and threshold >= 1.0)
        or (c.a == 2 and threshold >= 6.0)
        or (c.a == EVA_OBSTACLE_AHEAD and not reads_range)
    )


def _never_repeats(c: Command, reads_range: bool, moves: bool) -> bool:
    if c.op != Op.LOOP_EVA:
        return False
    return (c.a == EVA_OBSTACLE_AHEAD and not reads_range) or (c.a in (EVA_REACHED, EVA_CONTACT) and not moves)


def _scan(commands: list[Command], reads_range: bool, moves: bool, language: Language) -> list[Command]:
    """The commands of a segment that may run, given the current facts."""
    live = []
    for c in commands:
        live.append(c)
        if _always_stops(c, reads_range, language) or _never_repeats(c, reads_range, moves):
            break
    return live


def liveness(genome: Genome, language: Language = DEFAULT_LANGUAGE) -> Liveness:
    segments = _segments(genome)
    reads_range = moves = False
    enabled: set[int] = set()
    handlers: set[int] = set()
    while True:
        live: list[Command] = list(_scan(segments[MAIN], reads_range, moves, language))
        handlers = {
            eva for eva in HANDLER_EVAS
            if eva in enabled and segments[eva] and (reads_range if eva == EVA_OBSTACLE_AHEAD else moves)
        }
        for eva in sorted(handlers):
            live += _scan(segments[eva], reads_range, moves, language)
        facts = (
            any(c.op == Op.MONITOR and c.a == EVA_OBSTACLE_AHEAD for c in live),
            any(c.op == Op.MOVE for c in live),
            {c.a for c in live if c.op == Op.ENABLE},
        )
        if facts == (reads_range, moves, enabled):
            return Liveness(frozenset(c.index for c in live), frozenset(handlers), reads_range, moves)
        reads_range, moves, enabled = facts


def _no_effect(c: Command, live: Liveness) -> bool:
    if c.op == Op.NOP:
        return True
    if c.op == Op.LOOP_TIMES and c.a == 0:  # LOOP 1 TIMES: its body runs once, as without it
        return True
    return c.op in (Op.ENABLE, Op.DISABLE) and c.a not in live.live_handlers


def simplify(genome: Genome, level: str = "readable", language: Language = DEFAULT_LANGUAGE) -> Genome:
    """The effective program (see the module docstring for the two levels)."""
    if level not in ("exact", "readable"):
        raise ValueError(f"level must be 'exact' or 'readable', got {level!r}")
    live = liveness(genome, language)
    segments = _segments(genome)
    kept: list[tuple[str | int, list[Command]]] = []
    for name in [MAIN, *HANDLER_EVAS]:
        if name != MAIN and name not in live.live_handlers:
            continue
        commands = [c for c in segments[name] if c.index in live.live]
        if level == "readable":
            commands = [c for c in commands if not _no_effect(c, live)]
        kept.append((name, commands))
    rows: list[list[int]] = []
    pointers = {}
    for name, commands in kept:
        if name != MAIN:
            pointers[name] = len(rows)
        rows += [[int(c.op), c.a, c.b] for c in commands]
    if not rows:
        # Nothing can run. A genome needs a command: exactly, an empty main program with the NOP
        # in a handler that is never enabled (0 steps); readably, a main program of one NOP.
        return Genome(np.array([[int(Op.NOP), 0, 0]]), [0, 0, 0] if level == "exact" else [1, 1, 1])
    length = len(rows)
    # Handlers that are gone (or empty) point at the end; kept handlers keep their order.
    ordered = [pointers.get(eva, length) for eva in HANDLER_EVAS]
    for name, commands in kept:
        if name != MAIN and not commands:  # an emptied handler must not share a live one's start
            ordered[HANDLER_EVAS.index(name)] = length
    return Genome(np.array(rows, dtype=np.int64), ordered)


@dataclass(frozen=True)
class MoveDependence:
    """How a live MOVE of the effective program depends on the range sensor."""

    index: int
    segment: str | int
    scaled: bool  # inside a LOOP EVA 3 TIMES: how often it runs is set by a reading
    gated: bool  # after an IF EVA 3 … STOP, or in the EVA 3 handler: whether it runs depends on one

    @property
    def kind(self) -> str:
        if self.scaled:
            return "scaled by a reading"
        if self.gated:
            return "gated by a reading"
        return "fixed"


def move_dependence(genome: Genome, language: Language = DEFAULT_LANGUAGE) -> list[MoveDependence]:
    """For each MOVE that may run: is it scaled or gated by a range reading?"""
    live = liveness(genome, language)
    out = []
    for name, commands in _segments(genome).items():
        if name != MAIN and name not in live.live_handlers:
            continue
        scaled = False
        gated = name == EVA_OBSTACLE_AHEAD
        for c in commands:
            if c.index not in live.live:
                continue
            if c.op == Op.LOOP_EVA and c.a == EVA_OBSTACLE_AHEAD:
                scaled = True
            elif c.op == Op.IF_STOP and c.a == EVA_OBSTACLE_AHEAD:
                gated = True
            elif c.op == Op.MOVE:
                out.append(MoveDependence(c.index, name, scaled, gated))
    return sorted(out, key=lambda m: m.index)


@dataclass(frozen=True)
class ProgramAnalysis:
    original: str
    effective: str  # simplified text
    level: str  # the simplification used: "readable" or "exact"
    removed: int  # commands removed
    moves: list[MoveDependence] = field(default_factory=list)

    @property
    def reading_dependent_moves(self) -> int:
        return sum(1 for m in self.moves if m.scaled or m.gated)


def describe(genome: Genome, level: str = "readable", language: Language = DEFAULT_LANGUAGE) -> ProgramAnalysis:
    simple = simplify(genome, level, language)
    return ProgramAnalysis(
        original=format_program(genome, language),
        effective=format_program(simple, language),
        level=level,
        removed=genome.length - simple.length,
        moves=move_dependence(simple, language),
    )
