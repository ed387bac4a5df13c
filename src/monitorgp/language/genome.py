"""The genome: a fixed-length string of integer commands plus three handler pointers.

A genome of length L is an (L, 3) integer array of commands ``(opcode, a, b)`` and a pointer for
each interrupt handler (EVA 0, 1 and 3), all unconstrained integers read modulo their range.

Segments (the layout rule):

* each pointer is read modulo L + 1, so a pointer equal to L is an empty handler at the end;
* the main program runs from 0 to the smallest pointer (a pointer of 0: empty main program);
* a handler runs from its pointer to the next strictly larger pointer, or to L;
* when pointers are equal, the lower EVA's handler is empty and the highest one owns the code.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .opcodes import DEFAULT_LANGUAGE, EVA_COUNT, HANDLER_EVAS, OPCODE_COUNT, Language, Op

#: Position of each handler EVA in a genome's pointer array.
POINTER_INDEX = {eva: i for i, eva in enumerate(HANDLER_EVAS)}


@dataclass(frozen=True, eq=False)
class Genome:
    """One program in genome form. Fields may hold any integers (they are read modulo range)."""

    commands: np.ndarray  # (L, 3) int64
    pointers: np.ndarray  # (3,) int64: handler start of EVA 0, 1, 3

    def __post_init__(self) -> None:
        commands = np.array(self.commands, dtype=np.int64).reshape(-1, 3)
        pointers = np.array(self.pointers, dtype=np.int64).reshape(len(HANDLER_EVAS))
        if len(commands) == 0:
            raise ValueError("a genome needs at least one command")
        commands.setflags(write=False)
        pointers.setflags(write=False)
        object.__setattr__(self, "commands", commands)
        object.__setattr__(self, "pointers", pointers)

    @property
    def length(self) -> int:
        return len(self.commands)

    def canonical(self, language: Language = DEFAULT_LANGUAGE) -> Genome:
        """The same program with every field reduced to its legal range."""
        return Genome(
            language.canonical_commands(self.commands), np.mod(self.pointers, self.length + 1)
        )

    def key(self) -> bytes:
        """Bytes that identify the raw genome (equal keys: identical behaviour)."""
        return self.commands.tobytes() + b"|" + self.pointers.tobytes()

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Genome) and self.key() == other.key()

    def __hash__(self) -> int:
        return hash(self.key())

    def segments(self) -> Segments:
        main_end, starts, ends = segment_bounds(self.pointers[None, :], np.array([self.length]))
        return Segments(
            main=(0, int(main_end[0])),
            handlers={eva: (int(starts[0, eva]), int(ends[0, eva])) for eva in HANDLER_EVAS},
        )


@dataclass(frozen=True)
class Segments:
    """Half-open index ranges of the main program and of each handler (empty: start == end)."""

    main: tuple[int, int]
    handlers: dict[int, tuple[int, int]] = field(default_factory=dict)


_HANDLER_EVA_ARRAY = np.array(HANDLER_EVAS, dtype=np.int64)


@njit(cache=True)
def _layout(pointers, length, handler_start, handler_end):
    """The layout rule for one genome; fills handler bounds (by EVA) and returns main's end."""
    p = np.empty(3, dtype=np.int64)
    for i in range(3):
        p[i] = pointers[i] % (length + 1)
    for e in range(EVA_COUNT):
        handler_start[e] = 0
        handler_end[e] = 0
    for i in range(3):
        end = length
        for j in range(3):
            if p[j] > p[i] and p[j] < end:
                end = p[j]
        for j in range(i + 1, 3):
            if p[j] == p[i]:
                end = p[i]  # a higher EVA's handler starts here and owns the code
        eva = _HANDLER_EVA_ARRAY[i]
        handler_start[eva] = p[i]
        handler_end[eva] = end
    return min(p[0], min(p[1], p[2]))


def segment_bounds(
    pointers: np.ndarray, lengths: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The layout rule for a batch.

    Returns ``main_end`` (N,), and ``handler_start``/``handler_end`` (N, EVA_COUNT) indexed by
    EVA number (EVA 2, which has no handler, is always empty).
    """
    pointers = np.ascontiguousarray(pointers, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    n = len(pointers)
    main_end = np.zeros(n, dtype=np.int64)
    handler_start = np.zeros((n, EVA_COUNT), dtype=np.int64)
    handler_end = np.zeros((n, EVA_COUNT), dtype=np.int64)
    _layout_batch(pointers, lengths, main_end, handler_start, handler_end)
    return main_end, handler_start, handler_end


@njit(cache=True)
def _layout_batch(pointers, lengths, main_end, handler_start, handler_end):
    for i in range(pointers.shape[0]):
        main_end[i] = _layout(pointers[i], lengths[i], handler_start[i], handler_end[i])


@dataclass(frozen=True)
class GenomeBatch:
    """Many genomes as arrays, the form the evaluator and the GA work on.

    Genomes shorter than the batch width are padded with NOPs that lie past their length and
    are never executed.
    """

    commands: np.ndarray  # (N, L, 3) int64
    pointers: np.ndarray  # (N, 3) int64
    lengths: np.ndarray  # (N,) int64

    @classmethod
    def from_genomes(cls, genomes: list[Genome] | tuple[Genome, ...]) -> GenomeBatch:
        if len(genomes) == 0:
            raise ValueError("an empty batch of genomes")
        width = max(g.length for g in genomes)
        commands = np.zeros((len(genomes), width, 3), dtype=np.int64)
        for i, g in enumerate(genomes):
            commands[i, : g.length] = g.commands
        pointers = np.stack([g.pointers for g in genomes]).astype(np.int64)
        lengths = np.array([g.length for g in genomes], dtype=np.int64)
        return cls(commands, pointers, lengths)

    @classmethod
    def uniform(cls, commands: np.ndarray, pointers: np.ndarray) -> GenomeBatch:
        """A batch of genomes that all have the full width as length."""
        commands = np.asarray(commands, dtype=np.int64)
        lengths = np.full(len(commands), commands.shape[1], dtype=np.int64)
        return cls(commands, np.asarray(pointers, dtype=np.int64), lengths)

    def __len__(self) -> int:
        return len(self.commands)

    def slice(self, start: int, stop: int) -> GenomeBatch:
        """Genomes start … stop − 1 (views, not copies)."""
        return GenomeBatch(self.commands[start:stop], self.pointers[start:stop], self.lengths[start:stop])

    def genome(self, i: int) -> Genome:
        return Genome(self.commands[i, : self.lengths[i]], self.pointers[i])


@dataclass(frozen=True)
class DecodedBatch:
    """Genomes decoded into the flat arrays the compiled interpreter reads.

    ``argument`` holds the EVA number for EVA commands and the repeat count k for LOOP k TIMES;
    ``threshold`` holds c for IF commands.
    """

    ops: np.ndarray  # (N, L) int64
    argument: np.ndarray  # (N, L) int64
    threshold: np.ndarray  # (N, L) float64
    main_end: np.ndarray  # (N,)
    handler_start: np.ndarray  # (N, EVA_COUNT)
    handler_end: np.ndarray  # (N, EVA_COUNT)


@njit(cache=True)
def _wrap(value, modulus):
    """value modulo modulus; GA genomes are kept in range, so skip the division when it is."""
    if 0 <= value < modulus:
        return value
    return value % modulus


@njit(cache=True)
def _decode_kernel(commands, pointers, lengths, moduli, threshold_unit, out_ops, out_argument,
                   out_threshold, out_main_end, out_handler_start, out_handler_end):
    for i in range(commands.shape[0]):
        for j in range(commands.shape[1]):
            op = _wrap(commands[i, j, 0], OPCODE_COUNT) if j < lengths[i] else 0
            a = _wrap(commands[i, j, 1], moduli[op, 0])
            b = _wrap(commands[i, j, 2], moduli[op, 1])
            out_ops[i, j] = op
            out_argument[i, j] = a + 1 if op == _LOOP_TIMES else a
            out_threshold[i, j] = b * threshold_unit
        out_main_end[i] = _layout(pointers[i], lengths[i], out_handler_start[i], out_handler_end[i])


_LOOP_TIMES = int(Op.LOOP_TIMES)
_ENABLE = int(Op.ENABLE)


@njit(cache=True)
def _behaviour_rows(commands, pointers, lengths, moduli, out):
    """Fill ``out`` (N, 4 + 3·width): per genome the lengths of main and of the EVA 0, 1, 3
    handlers that can run, then their canonical commands in that order, then −1.

    A handler can run only if an ENABLE of its EVA lies in code that can run (the main program,
    or a handler that can run): the others are dead code whatever they hold. Operands a command
    does not use are canonical 0, and every field is reduced to its range.
    """
    width = commands.shape[1]
    ops = np.empty(width, dtype=np.int64)
    a_ = np.empty(width, dtype=np.int64)
    b_ = np.empty(width, dtype=np.int64)
    start = np.empty(EVA_COUNT, dtype=np.int64)
    end = np.empty(EVA_COUNT, dtype=np.int64)
    for i in range(commands.shape[0]):
        for j in range(width):
            op = _wrap(commands[i, j, 0], OPCODE_COUNT) if j < lengths[i] else 0
            ops[j] = op
            a_[j] = _wrap(commands[i, j, 1], moduli[op, 0])
            b_[j] = _wrap(commands[i, j, 2], moduli[op, 1])
        main_end = _layout(pointers[i], lengths[i], start, end)
        live = 0  # bit e: the handler of EVA e can run
        changed = True
        while changed:
            changed = False
            for s in range(4):  # main, then the handlers of EVA 0, 1, 3
                if s == 0:
                    lo, hi = 0, main_end
                else:
                    e = _HANDLER_EVA_ARRAY[s - 1]
                    if (live >> e) & 1 == 0:
                        continue
                    lo, hi = start[e], end[e]
                for j in range(lo, hi):
                    if ops[j] == _ENABLE and a_[j] != 2 and (live >> a_[j]) & 1 == 0:
                        live |= 1 << a_[j]
                        changed = True
        row = out[i]
        row[:] = -1
        k = 4
        for s in range(4):
            if s == 0:
                lo, hi = 0, main_end
            else:
                e = _HANDLER_EVA_ARRAY[s - 1]
                lo, hi = (start[e], end[e]) if (live >> e) & 1 else (0, 0)
            row[s] = hi - lo
            for j in range(lo, hi):
                row[k] = ops[j]
                row[k + 1] = a_[j]
                row[k + 2] = b_[j]
                k += 3


def behaviour_keys(batch: GenomeBatch, language: Language = DEFAULT_LANGUAGE) -> list[bytes]:
    """A key per genome that is equal for two genomes only if they run the same commands.

    Equal keys mean equal canonical code in the main program and in every handler that can run,
    so the genomes behave identically on every trial (every measure the same); what differs lies
    in dead code — handlers no reachable ENABLE switches on, operands a command ignores, values
    beyond an operand's range — which a mutation can change without changing the program.
    """
    n, width = batch.commands.shape[:2]
    # int16 holds every field (operands < 102, segment lengths <= width) in a quarter of the
    # bytes to hash; wider genomes than a GA's keep int64.
    rows = np.empty((n, 4 + 3 * width), dtype=np.int16 if width < 2**15 else np.int64)
    _behaviour_rows(np.ascontiguousarray(batch.commands, dtype=np.int64),
                    np.ascontiguousarray(batch.pointers, dtype=np.int64),
                    np.ascontiguousarray(batch.lengths, dtype=np.int64), language.modulus_table(), rows)
    return [row.tobytes() for row in rows]


def decode(batch: GenomeBatch, language: Language = DEFAULT_LANGUAGE) -> DecodedBatch:
    """Decode a batch for the interpreter (fields modulo range, LOOP k stored as k, layout)."""
    n, width = batch.commands.shape[:2]
    out = DecodedBatch(
        ops=np.empty((n, width), dtype=np.int64),
        argument=np.empty((n, width), dtype=np.int64),
        threshold=np.empty((n, width), dtype=np.float64),
        main_end=np.empty(n, dtype=np.int64),
        handler_start=np.empty((n, EVA_COUNT), dtype=np.int64),
        handler_end=np.empty((n, EVA_COUNT), dtype=np.int64),
    )
    _decode_kernel(
        np.ascontiguousarray(batch.commands, dtype=np.int64),
        np.ascontiguousarray(batch.pointers, dtype=np.int64),
        np.ascontiguousarray(batch.lengths, dtype=np.int64),
        language.modulus_table(),
        float(language.threshold_unit),
        out.ops,
        out.argument,
        out.threshold,
        out.main_end,
        out.handler_start,
        out.handler_end,
    )
    return out


def random_genome(
    rng: np.random.Generator, length: int = 30, language: Language = DEFAULT_LANGUAGE
) -> Genome:
    """A random genome with canonical fields: uniform opcodes, operands and pointers."""
    batch = random_batch(rng, 1, length, language)
    return batch.genome(0)


def random_batch(
    rng: np.random.Generator, count: int, length: int = 30, language: Language = DEFAULT_LANGUAGE
) -> GenomeBatch:
    """``count`` random genomes of ``length`` commands (canonical, uniform over each range)."""
    if length < 1:
        raise ValueError("genome length must be at least 1")
    raw = rng.integers(0, 2**31, size=(count, length, 3), dtype=np.int64)
    commands = language.canonical_commands(raw)
    pointers = rng.integers(0, length + 1, size=(count, len(HANDLER_EVAS)), dtype=np.int64)
    return GenomeBatch.uniform(commands, pointers)
