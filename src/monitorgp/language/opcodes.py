"""The agent language's commands and the legal ranges of their operands.

A command is stored in a genome as three unconstrained integers ``(opcode, a, b)``; every field
is read modulo its legal range, so any triple of integers is a legal command. This module says
what those ranges are and how a raw triple decodes into a command.

The opcode numbering is part of the genome format: mutation that raises or lowers an opcode by
one moves to a neighbour in this order, so related commands sit next to each other (the two LOOP
forms are adjacent, as are TURNLEFT/TURNRIGHT and ENABLE/DISABLE).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class Op(IntEnum):
    NOP = 0
    MOVE = 1
    TURNLEFT = 2
    TURNRIGHT = 3
    SETCOURSEGOAL = 4
    MONITOR = 5
    LOOP_TIMES = 6  # LOOP k TIMES
    LOOP_EVA = 7  # LOOP EVA n TIMES
    IF_STOP = 8  # IF EVA n <= c THEN STOP
    ENABLE = 9  # ENABLE EVA n
    DISABLE = 10  # DISABLE EVA n


OPCODE_COUNT = len(Op)

#: The number of environmental variables; an EVA operand is read modulo this.
EVA_COUNT = 4
EVA_REACHED, EVA_CONTACT, EVA_GOAL_DIRECTION, EVA_OBSTACLE_AHEAD = range(EVA_COUNT)

#: EVAs that own an interrupt handler (EVA 2, the fixed goal direction, has none).
HANDLER_EVAS = (EVA_REACHED, EVA_CONTACT, EVA_OBSTACLE_AHEAD)

#: Short keyword of each command, as used in traces and JSON (``op``).
OP_KEYWORD = {
    Op.NOP: "NOP",
    Op.MOVE: "MOVE",
    Op.TURNLEFT: "TURNLEFT",
    Op.TURNRIGHT: "TURNRIGHT",
    Op.SETCOURSEGOAL: "SETCOURSEGOAL",
    Op.MONITOR: "MONITOR",
    Op.LOOP_TIMES: "LOOP",
    Op.LOOP_EVA: "LOOP EVA",
    Op.IF_STOP: "IF",
    Op.ENABLE: "ENABLE",
    Op.DISABLE: "DISABLE",
}

#: Commands whose operand ``a`` names an EVA.
EVA_OPERAND_OPS = frozenset({Op.MONITOR, Op.LOOP_EVA, Op.IF_STOP, Op.ENABLE, Op.DISABLE})
#: Commands that are actions of the robot (they cost energy and update EVA 0/1 afterwards).
ACTION_OPS = frozenset({Op.MOVE, Op.TURNLEFT, Op.TURNRIGHT, Op.SETCOURSEGOAL})


@dataclass(frozen=True)
class Language:
    """Operand ranges of the language (docs/spec.md's defaults: LOOP 1..10, thresholds 0.0..10.0 by 0.1)."""

    loop_times_max: int = 10
    threshold_steps: int = 100  # thresholds are k * threshold_unit for k in 0..threshold_steps
    threshold_unit: float = 0.1

    def __post_init__(self) -> None:
        if self.loop_times_max < 1:
            raise ValueError("loop_times_max must be at least 1")
        if self.threshold_steps < 0:
            raise ValueError("threshold_steps must be non-negative")
        if not self.threshold_unit > 0:
            raise ValueError("threshold_unit must be positive")

    def operand_ranges(self, op: int) -> tuple[int, int]:
        """Moduli of operands a and b for ``op``; 1 means the operand is unused (always 0)."""
        if op == Op.LOOP_TIMES:
            return self.loop_times_max, 1
        if op == Op.IF_STOP:
            return EVA_COUNT, self.threshold_steps + 1
        if op in EVA_OPERAND_OPS:
            return EVA_COUNT, 1
        return 1, 1

    def modulus_table(self) -> np.ndarray:
        """(OPCODE_COUNT, 2) array: the moduli of a and b for each opcode (read-only, built once)."""
        return _modulus_table(self)

    def canonical_commands(self, commands: np.ndarray) -> np.ndarray:
        """Reduce raw (…, 3) integer commands to canonical form (every field in range)."""
        commands = np.asarray(commands, dtype=np.int64)
        op = np.mod(commands[..., 0], OPCODE_COUNT)
        moduli = self.modulus_table()[op]
        out = np.empty_like(commands)
        out[..., 0] = op
        out[..., 1] = np.mod(commands[..., 1], moduli[..., 0])
        out[..., 2] = np.mod(commands[..., 2], moduli[..., 1])
        return out

    def threshold(self, b: int) -> float:
        """The threshold value c of an IF command with canonical operand b."""
        return round(b * self.threshold_unit, 10)


@functools.lru_cache(maxsize=64)
def _modulus_table(language: Language) -> np.ndarray:
    # The GA asks for it for every mutated command: build it once per language.
    table = np.array([language.operand_ranges(op) for op in Op], dtype=np.int64)
    table.setflags(write=False)
    return table


DEFAULT_LANGUAGE = Language()
