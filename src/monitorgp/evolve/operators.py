"""Variation and selection: random commands, tournament selection, crossover and mutation.

All operators draw from the ``numpy.random.Generator`` they are given, in a fixed order, and
keep every field canonical (in range), so genomes stay legal and lengths never change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..language import DEFAULT_LANGUAGE, OPCODE_COUNT, Language, Op

MUTATION_KINDS = ("replace", "operand", "pointer", "opcode", "insert", "delete")
REPLACE, OPERAND, POINTER, OPCODE, INSERT, DELETE = range(len(MUTATION_KINDS))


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
        out[..., 1] = np.where(forced, 3, out[..., 1])
    return out


def random_command(rng: np.random.Generator, moduli: np.ndarray,
                   distribution: CommandDistribution = UNIFORM) -> tuple[int, int, int]:
    """One random command: the same draws, in the same order, as ``random_commands(rng, (1,))``
    (tested), without the cost of arrays — mutation draws one command at a time."""
    is_nop = rng.random() < distribution.nop_share
    drawn = 1 + int(rng.integers(0, OPCODE_COUNT - 1))
    op = int(Op.NOP) if is_nop else drawn
    a = int(rng.integers(0, moduli[op, 0]))
    b = int(rng.integers(0, moduli[op, 1]))
    if distribution.eva3_share != 1 / 4:
        q = (distribution.eva3_share - 0.25) / 0.75
        if rng.random() < q and _TAKES_EVA[op]:
            a = 3
    return op, a, b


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
    for i in np.flatnonzero(rng.random(n) < rate):
        j = int(rng.integers(0, n - 1))
        j += j >= i
        size = int(rng.integers(1, length + 1))
        a = int(rng.integers(0, length - size + 1))
        b = int(rng.integers(0, length - size + 1))
        segment = commands[i, a : a + size].copy()
        commands[i, a : a + size] = commands[j, b : b + size]
        commands[j, b : b + size] = segment
        changed[i] = changed[j] = True
    return changed


def mutate(
    rng: np.random.Generator,
    commands: np.ndarray,
    pointers: np.ndarray,
    rate: float,
    weights: tuple[float, ...],
    language: Language = DEFAULT_LANGUAGE,
    distribution: CommandDistribution = UNIFORM,
) -> np.ndarray:
    """Point mutations in place; returns which individuals changed.

    Each command mutates with probability ``rate``, by one of (weights, in MUTATION_KINDS order):
    replace it with a random command; raise or lower one of its operands by one (wrapping in
    its range; a command without operands is replaced instead); move one handler pointer by one
    (wrapping in 0..L); raise or lower its opcode by one, keeping its operands where they fit;
    insert a random command before it (the rest shifts right, the last command falls off, handler
    pointers after it follow); delete it (the rest shifts left, a NOP fills the end). Weights of
    kinds beyond those given are 0.
    """
    n, length, _ = commands.shape
    hit = rng.random((n, length)) < rate
    where = np.argwhere(hit)
    if len(where) == 0:
        return np.zeros(n, dtype=bool)
    p = np.zeros(len(MUTATION_KINDS))
    p[: len(weights)] = weights
    kinds = rng.choice(len(MUTATION_KINDS), size=len(where), p=p / p.sum())
    moduli = language.modulus_table()
    for (i, j), kind in zip(where, kinds, strict=True):
        op = int(commands[i, j, 0])
        if kind == OPERAND:
            used = [k for k in (1, 2) if moduli[op, k - 1] > 1]
            if not used:
                kind = REPLACE
            else:
                k = used[int(rng.integers(0, len(used)))]
                step = 1 if rng.random() < 0.5 else -1
                commands[i, j, k] = (commands[i, j, k] + step) % moduli[op, k - 1]
        if kind == REPLACE:
            commands[i, j] = random_command(rng, moduli, distribution)
        elif kind == POINTER:
            k = int(rng.integers(0, 3))
            step = 1 if rng.random() < 0.5 else -1
            pointers[i, k] = (pointers[i, k] + step) % (length + 1)
        elif kind == OPCODE:
            step = 1 if rng.random() < 0.5 else -1
            new = (op + step) % OPCODE_COUNT
            commands[i, j, 0] = new
            commands[i, j, 1] %= moduli[new, 0]
            commands[i, j, 2] %= moduli[new, 1]
        elif kind == INSERT:
            insert_command(commands[i], pointers[i], j, np.array(random_command(rng, moduli, distribution)))
        elif kind == DELETE:
            delete_command(commands[i], pointers[i], j)
    return hit.any(axis=1)


def insert_command(commands: np.ndarray, pointers: np.ndarray, j: int, command: np.ndarray) -> None:
    """Put ``command`` at position j of one genome, in place: later commands shift right (the
    last falls off) and handler pointers after j follow them (capped at the length)."""
    length = len(commands)
    commands[j + 1 :] = commands[j:-1].copy()
    commands[j] = command
    pointers[:] = np.where(pointers > j, np.minimum(pointers + 1, length), pointers)


def delete_command(commands: np.ndarray, pointers: np.ndarray, j: int) -> None:
    """Remove position j of one genome, in place: later commands shift left, a NOP fills the end,
    handler pointers after j follow."""
    commands[j:-1] = commands[j + 1 :].copy()
    commands[-1] = (int(Op.NOP), 0, 0)
    pointers[:] = np.where(pointers > j, pointers - 1, pointers)
