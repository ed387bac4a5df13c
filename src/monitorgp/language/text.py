"""Program text: the assembler (text → genome) and the disassembler (genome → text).

Text form: one command per line, case-insensitive, ``#`` starts a comment, blank lines are
ignored. A ``MAIN:`` section comes first, then any of ``EVA 0 HANDLER:``, ``EVA 1 HANDLER:``,
``EVA 3 HANDLER:`` in the order they sit in the genome. Commands before any header belong to
the main program. A handler that is not written is empty.

Canonical text, what :func:`format_program` prints, has ``MAIN:`` then the non-empty handlers in
genome order, each command indented by two spaces, thresholds with one decimal; parsing it and
printing again gives the same text.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .genome import POINTER_INDEX, Genome
from .opcodes import DEFAULT_LANGUAGE, HANDLER_EVAS, Language, Op


class ProgramSyntaxError(ValueError):
    """A program text that does not parse; ``str()`` is one line naming the place."""

    def __init__(self, source: str, line: int, message: str) -> None:
        self.source, self.line, self.message = source, line, message
        super().__init__(f"{source}:{line}: {message}")


_EVA = r"EVA\s+(\d+)"
_NUMBER = r"([0-9]+(?:\.[0-9]*)?|\.[0-9]+)"
_PATTERNS: list[tuple[Op, re.Pattern[str]]] = [
    (Op.NOP, re.compile(r"NOP")),
    (Op.MOVE, re.compile(r"MOVE")),
    (Op.TURNLEFT, re.compile(r"TURNLEFT")),
    (Op.TURNRIGHT, re.compile(r"TURNRIGHT")),
    (Op.SETCOURSEGOAL, re.compile(r"SETCOURSEGOAL")),
    (Op.MONITOR, re.compile(rf"MONITOR\s+{_EVA}")),
    (Op.LOOP_EVA, re.compile(rf"LOOP\s+{_EVA}\s+TIMES")),
    (Op.LOOP_TIMES, re.compile(r"LOOP\s+(\d+)\s+TIMES")),
    (Op.IF_STOP, re.compile(rf"IF\s+{_EVA}\s*<=\s*{_NUMBER}\s+THEN\s+STOP")),
    (Op.ENABLE, re.compile(rf"ENABLE\s+{_EVA}")),
    (Op.DISABLE, re.compile(rf"DISABLE\s+{_EVA}")),
]
_HEADER = re.compile(r"(?:(MAIN)|EVA\s+(\d+)\s+HANDLER)\s*:")
_EXPECTED_COMMAND = (
    "expected a command (NOP, MOVE, TURNLEFT, TURNRIGHT, SETCOURSEGOAL, MONITOR EVA n, "
    "LOOP k TIMES, LOOP EVA n TIMES, IF EVA n <= c THEN STOP, ENABLE EVA n, DISABLE EVA n) "
    "or a section header (MAIN:, EVA 0|1|3 HANDLER:)"
)


@dataclass(frozen=True)
class _Section:
    eva: int | None  # None: main program
    start: int
    line: int


def _parse_command(
    text: str, source: str, line: int, language: Language
) -> tuple[int, int, int]:
    upper = text.upper()
    for op, pattern in _PATTERNS:
        match = pattern.fullmatch(upper)
        if match is None:
            continue
        groups = match.groups()
        if op in (Op.MONITOR, Op.LOOP_EVA, Op.IF_STOP, Op.ENABLE, Op.DISABLE):
            eva = int(groups[0])
            if eva > 3:
                raise ProgramSyntaxError(source, line, f"EVA {eva} does not exist (EVAs are 0-3)")
            if op == Op.IF_STOP:
                return int(op), eva, _parse_threshold(groups[1], source, line, language)
            return int(op), eva, 0
        if op == Op.LOOP_TIMES:
            k = int(groups[0])
            if not 1 <= k <= language.loop_times_max:
                raise ProgramSyntaxError(
                    source, line, f"LOOP count {k} out of range (expected 1-{language.loop_times_max})"
                )
            return int(op), k - 1, 0
        return int(op), 0, 0
    raise ProgramSyntaxError(source, line, f"{_EXPECTED_COMMAND}, got {text!r}")


# Per language, the command each raw line that held one parses to. The yardsticks assemble tens of
# thousands of baseline programs made of the same few lines, and looking a raw line up once per
# line is what keeps assembling them from costing more than simulating them. Bounded: emptied when
# full, since it only saves work.
_KNOWN_LINES: dict[Language, dict[str, tuple[int, int, int]]] = {}
_KNOWN_LINES_LIMIT = 65536


def _known_lines(language: Language) -> dict[str, tuple[int, int, int]]:
    known = _KNOWN_LINES.get(language)
    if known is None or len(known) > _KNOWN_LINES_LIMIT:
        known = _KNOWN_LINES[language] = {}
    return known


def _parse_threshold(text: str, source: str, line: int, language: Language) -> int:
    value = float(text)
    steps = value / language.threshold_unit
    b = round(steps)
    limit = language.threshold_steps * language.threshold_unit
    if abs(steps - b) > 1e-6 or not 0 <= b <= language.threshold_steps:
        raise ProgramSyntaxError(
            source,
            line,
            f"threshold {text} is not one of 0.0, {language.threshold_unit:g}, ..., {limit:g}",
        )
    return b


def parse_program(
    text: str, source: str = "<program>", language: Language = DEFAULT_LANGUAGE
) -> Genome:
    """Assemble program text into a genome (canonical fields). Raises ProgramSyntaxError."""
    commands: list[tuple[int, int, int]] = []
    sections: list[_Section] = []
    known = _known_lines(language)
    for number, raw_line in enumerate(text.splitlines(), start=1):
        command = known.get(raw_line)
        if command is not None:
            commands.append(command)
            continue
        content = raw_line.split("#", 1)[0].strip()
        if not content:
            continue
        content = " ".join(content.split())
        if content.endswith(":"):  # only a header ends so
            header = _HEADER.fullmatch(content.upper())
            if header is not None:
                sections.append(_header_section(header, sections, len(commands), source, number))
                continue
            raise ProgramSyntaxError(
                source, number, f"expected a section header (MAIN:, EVA 0|1|3 HANDLER:), got {content!r}"
            )
        command = _parse_command(content, source, number, language)
        known[raw_line] = command
        commands.append(command)
    if not commands:
        raise ProgramSyntaxError(source, max(1, len(text.splitlines())), "the program has no commands")
    length = len(commands)
    pointers = np.full(len(HANDLER_EVAS), length, dtype=np.int64)
    handler_sections = [s for s in sections if s.eva is not None]
    for i, section in enumerate(handler_sections):
        end = handler_sections[i + 1].start if i + 1 < len(handler_sections) else length
        # An empty handler section is the same program as no handler: put it at the end, where
        # the layout rule makes every pointer equal to the length empty.
        pointers[POINTER_INDEX[section.eva]] = section.start if end > section.start else length
    return Genome(np.array(commands, dtype=np.int64), pointers)


def _header_section(
    header: re.Match[str], sections: list[_Section], position: int, source: str, line: int
) -> _Section:
    if header.group(1):
        if sections or position > 0:
            raise ProgramSyntaxError(source, line, "MAIN: must be the first section")
        return _Section(None, position, line)
    eva = int(header.group(2))
    if eva not in HANDLER_EVAS:
        raise ProgramSyntaxError(
            source, line, f"EVA {eva} has no interrupt handler (expected EVA 0, 1 or 3)"
        )
    for earlier in sections:
        if earlier.eva == eva:
            raise ProgramSyntaxError(
                source, line, f"second EVA {eva} HANDLER: section (first on line {earlier.line})"
            )
    return _Section(eva, position, line)


def format_command(op: int, a: int, b: int, language: Language = DEFAULT_LANGUAGE) -> str:
    """Text of one command given raw fields (they are reduced modulo their range first)."""
    op, a, b = (int(v) for v in language.canonical_commands(np.array([op, a, b]))[:3])
    op = Op(op)
    if op == Op.MONITOR:
        return f"MONITOR EVA {a}"
    if op == Op.LOOP_TIMES:
        return f"LOOP {a + 1} TIMES"
    if op == Op.LOOP_EVA:
        return f"LOOP EVA {a} TIMES"
    if op == Op.IF_STOP:
        return f"IF EVA {a} <= {language.threshold(b):.1f} THEN STOP"
    if op == Op.ENABLE:
        return f"ENABLE EVA {a}"
    if op == Op.DISABLE:
        return f"DISABLE EVA {a}"
    return op.name


def format_program(genome: Genome, language: Language = DEFAULT_LANGUAGE) -> str:
    """Canonical text of a genome: ``MAIN:`` then the non-empty handlers in genome order."""
    segments = genome.segments()
    lines = ["MAIN:"]
    lines += [f"  {format_command(*genome.commands[i], language)}" for i in range(*segments.main)]
    for eva, (start, end) in sorted(segments.handlers.items(), key=lambda item: item[1]):
        if end > start:
            lines.append(f"EVA {eva} HANDLER:")
            lines += [f"  {format_command(*genome.commands[i], language)}" for i in range(start, end)]
    return "\n".join(lines) + "\n"


def read_program(path: str, language: Language = DEFAULT_LANGUAGE) -> Genome:
    """Read a program file; errors (unreadable file, syntax) are ProgramSyntaxError/OSError."""
    with open(path, encoding="utf-8") as handle:
        text = handle.read()
    return parse_program(text, source=path, language=language)
