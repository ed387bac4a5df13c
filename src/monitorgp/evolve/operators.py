"""Variation and selection: random commands, tournament selection, crossover and mutation.

All operators draw from the ``numpy.random.Generator`` they are given, in a fixed order, and
keep every field canonical (in range), so genomes stay legal and lengths never change. The loops
that draw one value at a time (mutation, crossover) are compiled: numba's Generator methods
draw exactly what NumPy's do from the same Generator (tested through whole runs, which are
reproduced bit for bit), and with ``NUMBA_DISABLE_JIT=1`` the same code runs as plain Python.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..language import DEFAULT_LANGUAGE, EVA_OBSTACLE_AHEAD, OPCODE_COUNT, Language, Op

MUTATION_KINDS = ("replace", "operand", "pointer", "opcode", "insert", "delete", "duplicate", "transpose", "unroll",
                  "duplicate_block")
REPLACE, OPERAND, POINTER, OPCODE, INSERT, DELETE, DUPLICATE, TRANSPOSE, UNROLL, DUPLICATE_BLOCK = range(
    len(MUTATION_KINDS))
#: How an insertion or a duplication makes room: the genome's last command falls off, or the
#: first NOP at or after the new command is overwritten (the last falls off only in a genome
#: with no NOP there), so that the code after it is kept: linear GP's maximum-length rule.
INSERTION_ROOMS = ("last", "nop")
#: What a pointer mutation does past an end of 0..L: wraps to the other end (L + 1 → 0, which
#: empties the main program), or reflects (L + 1 → L − 1).
POINTER_ENDS = ("wrap", "reflect")
#: The most commands a transposition moves, and a block duplication copies.
MAX_TRANSPOSED = 4


@dataclass(frozen=True)
class CommandDistribution:
    """How a random command is drawn (initial genomes, replacement, insertion).

    NOP with probability ``nop_share``, the other opcodes uniformly; operands uniformly, except
    that an EVA operand is 3 — the range sensor, the only EVA with something to read — with
    probability ``eva3_share`` and otherwise uniform over 0..3 (1/4: plain uniform).
    """

    nop_share: float = 1 / OPCODE_COUNT
    eva3_share: float = 1 / 4


UNIFORM = CommandDistribution()
_NOP = int(Op.NOP)
_LOOP_TIMES = int(Op.LOOP_TIMES)
_LOOP_EVA = int(Op.LOOP_EVA)
#: Whether an opcode takes an EVA operand, by opcode.
_TAKES_EVA = np.isin(np.arange(OPCODE_COUNT), [int(o) for o in (Op.MONITOR, Op.LOOP_EVA, Op.IF_STOP, Op.ENABLE,
                                                               Op.DISABLE)])


def random_commands(
    rng: np.random.Generator,
    shape: tuple[int, ...],
    language: Language = DEFAULT_LANGUAGE,
    distribution: CommandDistribution = UNIFORM,
) -> np.ndarray:
    """Random canonical commands drawn from ``distribution``."""
    is_nop = rng.random(shape) < distribution.nop_share
    op = np.where(is_nop, int(Op.NOP), 1 + rng.integers(0, OPCODE_COUNT - 1, size=shape))
    moduli = language.modulus_table()[op]
    out = np.empty((*shape, 3), dtype=np.int64)
    out[..., 0] = op
    out[..., 1] = rng.integers(0, moduli[..., 0])
    out[..., 2] = rng.integers(0, moduli[..., 1])
    if distribution.eva3_share != 1 / 4:
        # P(3) = eva3_share overall: 3 with probability q, else uniform (which includes 3).
        q = (distribution.eva3_share - 0.25) / 0.75
        forced = _TAKES_EVA[op] & (rng.random(shape) < q)
        out[..., 1] = np.where(forced, EVA_OBSTACLE_AHEAD, out[..., 1])
    return out


def _forced_eva3(distribution: CommandDistribution) -> float:
    """The probability q with which an EVA operand is forced to 3 (so that P(3) = eva3_share
    overall: 3 with probability q, else uniform, which includes 3); −1: plain uniform, no draw."""
    return -1.0 if distribution.eva3_share == 1 / 4 else (distribution.eva3_share - 0.25) / 0.75


@njit(cache=True)
def _draw_command(rng, moduli, nop_share, forced_eva3, takes_eva):
    is_nop = rng.random() < nop_share
    drawn = 1 + rng.integers(0, OPCODE_COUNT - 1)
    op = _NOP if is_nop else drawn
    a = rng.integers(0, moduli[op, 0])
    b = rng.integers(0, moduli[op, 1])
    if forced_eva3 >= 0.0 and rng.random() < forced_eva3 and takes_eva[op]:
        a = 3
    return op, a, b


def random_command(rng: np.random.Generator, moduli: np.ndarray,
                   distribution: CommandDistribution = UNIFORM) -> tuple[int, int, int]:
    """One random command: the same draws, in the same order, as ``random_commands(rng, (1,))``
    (tested), without the cost of arrays — mutation draws one command at a time."""
    forced = _forced_eva3(distribution)
    with _signals_deferred():
        op, a, b = _draw_command(rng, moduli, distribution.nop_share, forced, _TAKES_EVA)
    return int(op), int(a), int(b)


_DEFERRED_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold SIGINT's and SIGTERM's Python handlers back while a compiled function takes a Generator.

    Numba unboxes a Generator by calling into Python (its bit generator's ctypes interface) and
    does not check for an error there: a handler that raised at that moment (a Ctrl-C) crashed
    the process with a segmentation fault instead of interrupting it. Within the block a signal is
    only recorded; after it, the handler that was in place gets it, so the interrupt still lands,
    one call later. Python runs signal handlers in the main thread only, so elsewhere there is
    nothing to hold back."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[tuple[int, object]] = []
    before = {s: signal.signal(s, lambda signum, frame: held.append((signum, frame))) for s in _DEFERRED_SIGNALS}
    try:
        yield
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)
        for signum, frame in held:
            handler = before[signum]
            if callable(handler):
                handler(signum, frame)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


def initial_population(
    rng: np.random.Generator, size: int, length: int, language: Language,
    distribution: CommandDistribution = UNIFORM,
) -> tuple[np.ndarray, np.ndarray]:
    """(commands, pointers) of ``size`` random genomes; pointers uniform in 0..length."""
    commands = random_commands(rng, (size, length), language, distribution)
    pointers = rng.integers(0, length + 1, size=(size, 3), dtype=np.int64)
    return commands, pointers


def tournament(rng: np.random.Generator, fitness: np.ndarray, count: int, size: int) -> np.ndarray:
    """Indices of ``count`` winners of tournaments of ``size`` drawn with replacement.

    A tie goes to the contestant drawn first.
    """
    contestants = rng.integers(0, len(fitness), size=(count, size))
    winner = np.argmax(fitness[contestants], axis=1)
    return contestants[np.arange(count), winner]


def crossover(rng: np.random.Generator, commands: np.ndarray, rate: float) -> np.ndarray:
    """Segment crossover in place; returns which individuals changed.

    Each individual takes part with probability ``rate``: a partner is drawn among the others,
    a segment length 1..L, and a start in each parent independently; the segments are swapped.
    """
    n, length, _ = commands.shape
    changed = np.zeros(n, dtype=bool)
    if n < 2:
        return changed
    takers = np.flatnonzero(rng.random(n) < rate)
    with _signals_deferred():
        _crossover_pairs(rng, commands, takers, changed)
    return changed


@njit(cache=True)
def _crossover_pairs(rng, commands, takers, changed):
    n, length, _ = commands.shape
    for i in takers:
        j = rng.integers(0, n - 1)
        if j >= i:
            j += 1
        size = rng.integers(1, length + 1)
        a = rng.integers(0, length - size + 1)
        b = rng.integers(0, length - size + 1)
        # Element by element: a slice assignment would make numba compile its shape-mismatch
        # error message (string formatting), which took most of this module's compile time.
        for k in range(size):
            for f in range(3):
                kept = commands[i, a + k, f]
                commands[i, a + k, f] = commands[j, b + k, f]
                commands[j, b + k, f] = kept
        changed[i] = True
        changed[j] = True


def mutate(
    rng: np.random.Generator,
    commands: np.ndarray,
    pointers: np.ndarray,
    rate: float,
    weights: tuple[float, ...],
    language: Language = DEFAULT_LANGUAGE,
    distribution: CommandDistribution = UNIFORM,
    insertion_room: str = "last",
    pointer_ends: str = "wrap",
) -> np.ndarray:
    """Point mutations in place; returns which individuals changed.

    Each command mutates with probability ``rate``, by one of (weights, in MUTATION_KINDS order):
    replace it with a random command; raise or lower one of its operands by one (wrapping in
    its range; a command without operands is replaced instead); move one handler pointer by one
    (wrapping in 0..L); raise or lower its opcode by one, keeping its operands where they fit;
    insert a random command before it (the rest shifts right, the last command falls off, handler
    pointers after it follow); delete it (the rest shifts left, a NOP fills the end); duplicate it
    (a copy enters before it, shifting as an insertion does); transpose it (it and up to
    MAX_TRANSPOSED − 1 commands after it, within its segment, move to another place of the same
    segment: a loop's body is the rest of its segment, so the order of commands is meaning);
    unroll or roll it (:func:`unroll_or_roll`: a trailing ``LOOP k TIMES`` written out as its
    copies, or copies rolled into one); duplicate the block of it and up to MAX_TRANSPOSED − 1
    commands after it, within its segment (:func:`duplicate_block`: the copy enters before the
    block, shifting as insertions do). Weights of kinds beyond those given are 0 (a kind of weight 0 changes no draw: the choice of
    kind reads the same uniforms).

    ``insertion_room`` and ``pointer_ends`` (INSERTION_ROOMS, POINTER_ENDS) choose how an
    insertion makes room and what a pointer does at the ends; the first of each is the rule
    stored runs were made with.
    """
    n, length, _ = commands.shape
    hit = rng.random((n, length)) < rate
    # C order always: argwhere's layout varies with the count, and numba compiles one version
    # of _mutate_at per layout it meets (warm_up can then compile the only one used).
    where = np.ascontiguousarray(np.argwhere(hit))
    if len(where) == 0:
        return np.zeros(n, dtype=bool)
    p = np.zeros(len(MUTATION_KINDS))
    p[: len(weights)] = weights
    kinds = rng.choice(len(MUTATION_KINDS), size=len(where), p=p / p.sum())
    if insertion_room not in INSERTION_ROOMS or pointer_ends not in POINTER_ENDS:
        raise ValueError(f"insertion_room must be one of {INSERTION_ROOMS} and pointer_ends one of {POINTER_ENDS}, "
                         f"got {insertion_room!r} and {pointer_ends!r}")
    moduli, forced = language.modulus_table(), _forced_eva3(distribution)
    with _signals_deferred():
        _mutate_at(rng, commands, pointers, where, kinds, moduli, distribution.nop_share, forced, _TAKES_EVA,
                   insertion_room == "nop", pointer_ends == "reflect")
    return hit.any(axis=1)


@njit(cache=True)
def _mutate_at(rng, commands, pointers, where, kinds, moduli, nop_share, forced_eva3, takes_eva, into_nop,
               reflect):
    """The mutations of mutate(), one by one, in order: position (i, j) by kind."""
    length = commands.shape[1]
    for m in range(where.shape[0]):
        i = where[m, 0]
        j = where[m, 1]
        kind = kinds[m]
        op = commands[i, j, 0]
        if kind == OPERAND:
            used_first = moduli[op, 0] > 1
            used = int(used_first) + int(moduli[op, 1] > 1)
            if used == 0:
                kind = REPLACE
            else:
                pick = rng.integers(0, used)
                k = 1 if used_first and pick == 0 else 2
                step = 1 if rng.random() < 0.5 else -1
                commands[i, j, k] = (commands[i, j, k] + step) % moduli[op, k - 1]
        if kind == REPLACE:
            commands[i, j, 0], commands[i, j, 1], commands[i, j, 2] = _draw_command(
                rng, moduli, nop_share, forced_eva3, takes_eva)
        elif kind == POINTER:
            k = rng.integers(0, 3)
            step = 1 if rng.random() < 0.5 else -1
            moved = pointers[i, k] + step
            if not reflect:
                moved %= length + 1
            elif moved < 0 or moved > length:
                moved = pointers[i, k] - step if length > 0 else 0
            pointers[i, k] = moved
        elif kind == OPCODE:
            step = 1 if rng.random() < 0.5 else -1
            new = (op + step) % OPCODE_COUNT
            commands[i, j, 0] = new
            commands[i, j, 1] %= moduli[new, 0]
            commands[i, j, 2] %= moduli[new, 1]
        elif kind == INSERT:
            op, a, b = _draw_command(rng, moduli, nop_share, forced_eva3, takes_eva)
            insert_command(commands[i], pointers[i], j, op, a, b, into_nop)
        elif kind == DELETE:
            delete_command(commands[i], pointers[i], j)
        elif kind == DUPLICATE:
            insert_command(commands[i], pointers[i], j, commands[i, j, 0], commands[i, j, 1], commands[i, j, 2],
                           into_nop)
        elif kind == TRANSPOSE:
            size = rng.integers(1, MAX_TRANSPOSED + 1)
            to = rng.random()
            transpose_commands(commands[i], pointers[i], j, size, to)
        elif kind == UNROLL:
            unroll_or_roll(commands[i], pointers[i], j, moduli[_LOOP_TIMES, 0])
        elif kind == DUPLICATE_BLOCK:
            duplicate_block(commands[i], pointers[i], j, rng.integers(1, MAX_TRANSPOSED + 1), into_nop)


@njit(cache=True)
def insert_command(commands, pointers, j, op, a, b, into_nop=False):
    """Put the command (op, a, b) at position j of one genome, in place: later commands shift
    right and handler pointers among them follow (capped at the length). The last command falls
    off; with ``into_nop`` the shift ends instead at the first NOP at or after j, which the
    command before it overwrites (the last falls off only when there is none)."""
    length = commands.shape[0]
    end = length - 1  # the position whose command is lost
    if into_nop:
        for q in range(j, length):
            if commands[q, 0] == _NOP:
                end = q
                break
    for k in range(end, j, -1):
        commands[k, 0] = commands[k - 1, 0]
        commands[k, 1] = commands[k - 1, 1]
        commands[k, 2] = commands[k - 1, 2]
    commands[j, 0] = op
    commands[j, 1] = a
    commands[j, 2] = b
    for k in range(pointers.shape[0]):
        # a segment starting in j+1..end starts one later; a pointer of L stays L
        if j < pointers[k] <= end:
            pointers[k] += 1


@njit(cache=True)
def duplicate_block(commands, pointers, j, size, into_nop=False):
    """Tandem duplication of one genome, in place: the block of ``size`` commands from j (cut at
    the end of j's segment) is copied, and the copy enters before it, one insertion a command
    (:func:`insert_command`), so the segment holds the block twice. Where a step of a strategy is
    several commands at once (a reduction of gain g gains by g more blind MOVEs, and loses or
    stands still by fewer), one duplication takes the whole step."""
    length = commands.shape[0]
    _, end = segment_of(pointers, length, j)
    size = min(size, end - j)
    block = commands[j : j + size].copy()
    for t in range(size - 1, -1, -1):
        insert_command(commands, pointers, j, block[t, 0], block[t, 1], block[t, 2], into_nop)


@njit(cache=True)
def segment_of(pointers, length, j):
    """(start, end) of the segment holding position j: the main program or a handler, as the
    genome's canonical pointers (0..L) cut it."""
    start = 0
    end = length
    for k in range(pointers.shape[0]):
        p = pointers[k]
        if p <= j and p > start:
            start = p
        if p > j and p < end:
            end = p
    return start, end


@njit(cache=True)
def transpose_commands(commands, pointers, j, size, to):
    """Move the block of ``size`` commands from position j (fewer where its segment ends first) to
    another place in the same segment, in place; ``to`` in [0, 1) picks the place among the others
    uniformly. Pointers do not change: the segment keeps its commands, in another order."""
    start, end = segment_of(pointers, commands.shape[0], j)
    size = min(size, end - j)
    places = end - start - size  # block starts other than j
    if places <= 0:
        return
    d = start + int(to * places)
    if d >= j:
        d += 1  # skip j itself
    block = commands[j:j + size].copy()
    if d < j:
        # commands d..j-1 move right by size
        for k in range(j - 1, d - 1, -1):
            for f in range(3):
                commands[k + size, f] = commands[k, f]
    else:
        # commands j+size..d+size-1 move left by size
        for k in range(j + size, d + size):
            for f in range(3):
                commands[k - size, f] = commands[k, f]
    for k in range(size):
        for f in range(3):
            commands[d + k, f] = block[k, f]


@njit(cache=True)
def delete_command(commands, pointers, j):
    """Remove position j of one genome, in place: later commands shift left, a NOP fills the end,
    handler pointers after j follow."""
    length = commands.shape[0]
    for k in range(j, length - 1):
        commands[k, 0] = commands[k + 1, 0]
        commands[k, 1] = commands[k + 1, 1]
        commands[k, 2] = commands[k + 1, 2]
    commands[length - 1, 0] = _NOP
    commands[length - 1, 1] = 0
    commands[length - 1, 2] = 0
    for k in range(pointers.shape[0]):
        if pointers[k] > j:
            pointers[k] -= 1


@njit(cache=True)
def _straight(commands, first, last):
    """Whether commands first … last − 1 hold no loop (each runs once, in order, when reached)."""
    for k in range(first, last):
        if commands[k, 0] == _LOOP_TIMES or commands[k, 0] == _LOOP_EVA:
            return False
    return True


@njit(cache=True)
def unroll_or_roll(commands, pointers, j, loop_max):
    """Unroll the loop at position j, or roll the commands from j, in place, where that keeps what
    the program does; otherwise change nothing. Returns whether the genome changed.

    A loop runs to the end of its segment, so nothing can follow ``LOOP k TIMES`` and a body
    written out can grow commands after it: the step from one form to the other, which no
    insertion makes without losing on the way, is one mutation here.

    * *Unroll*: a ``LOOP k TIMES`` at j whose body, the rest of its segment, holds no loop becomes
      the body's k copies. The k·b − b − 1 more places come from NOPs elsewhere in the genome
      (the segment's own before j first, nearest first, then the others from the genome's end);
      without enough NOPs nothing changes. Handler pointers follow the commands.
    * *Roll*: commands j … the segment's end that are r ≥ 2 copies of a block without loops
      (the shortest such block, r at most ``loop_max``) become ``LOOP r TIMES`` and the block,
      preceded by NOPs for the places freed, so that no pointer moves.

    The moves, turns, readings and stops are the same, in the same order; only the steps differ
    (a LOOP command and a NOP each take one, as every command does), so a program near the step
    budget may end differently.
    """
    length = commands.shape[0]
    start, end = segment_of(pointers, length, j)
    if commands[j, 0] == _LOOP_TIMES:
        body = end - (j + 1)
        count = commands[j, 1] + 1
        if body < 1 or not _straight(commands, j + 1, end):
            return False
        extra = count * body - body - 1
        if extra < 0:  # LOOP 1 TIMES: its body alone, and a NOP before it
            commands[j, 0], commands[j, 1], commands[j, 2] = _NOP, 0, 0
            return True
        # the NOPs that make room: the segment's own before j (nearest first), then from the end
        removed = np.zeros(length, dtype=np.bool_)
        found = 0
        for q in range(j - 1, start - 1, -1):
            if found < extra and commands[q, 0] == _NOP:
                removed[q] = True
                found += 1
        for q in range(length - 1, -1, -1):
            if found < extra and (q < start or q >= end) and commands[q, 0] == _NOP and not removed[q]:
                removed[q] = True
                found += 1
        if found < extra:
            return False
        out = np.empty_like(commands)
        new_at = np.zeros(length + 1, dtype=np.int64)  # where each old position's boundary goes
        n = 0
        for q in range(length):
            new_at[q] = n
            if removed[q] or j < q < end:
                continue
            if q == j:
                for _ in range(count):
                    for k in range(j + 1, end):
                        out[n, 0], out[n, 1], out[n, 2] = commands[k, 0], commands[k, 1], commands[k, 2]
                        n += 1
            else:
                out[n, 0], out[n, 1], out[n, 2] = commands[q, 0], commands[q, 1], commands[q, 2]
                n += 1
        new_at[length] = n
        for k in range(pointers.shape[0]):
            pointers[k] = new_at[pointers[k]]
        commands[:, :] = out
        return True
    span = end - j
    for block in range(1, span // 2 + 1):
        if span % block != 0 or span // block > loop_max:
            continue
        if not _straight(commands, j, j + block):
            return False
        same = True
        for q in range(j + block, end):
            if (commands[q, 0] != commands[q - block, 0] or commands[q, 1] != commands[q - block, 1]
                    or commands[q, 2] != commands[q - block, 2]):
                same = False
                break
        if not same:
            continue
        copies = span // block
        freed = span - block - 1
        kept = commands[j:j + block].copy()
        for q in range(j, j + freed):
            commands[q, 0], commands[q, 1], commands[q, 2] = _NOP, 0, 0
        at = j + freed
        commands[at, 0], commands[at, 1], commands[at, 2] = _LOOP_TIMES, copies - 1, 0
        for k in range(block):
            commands[at + 1 + k, 0], commands[at + 1 + k, 1], commands[at + 1 + k, 2] = kept[k, 0], kept[k, 1], kept[k, 2]
        return True
    return False


def warm_up() -> None:
    """Compile (or load from numba's cache) the compiled operators, on tiny inputs of the types
    the GA gives them: an experiment's workers call it first so that they do not all compile at
    once (experiment.runner.warm_up)."""
    rng = np.random.default_rng(0)
    distribution = CommandDistribution(1 / OPCODE_COUNT, 0.5)
    commands, pointers = initial_population(rng, 2, 5, DEFAULT_LANGUAGE, distribution)
    crossover(rng, commands, 1.0)
    mutate(rng, commands, pointers, 1.0, (1.0,) * len(MUTATION_KINDS), DEFAULT_LANGUAGE, distribution)
