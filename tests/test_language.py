"""The genome layout, decoding, and the program text format (assembler and disassembler)."""

from __future__ import annotations

import numpy as np
import pytest

from monitorgp import strategies
from monitorgp.language import (
    DEFAULT_LANGUAGE,
    Genome,
    GenomeBatch,
    Op,
    ProgramSyntaxError,
    decode,
    format_program,
    parse_program,
    random_batch,
    segment_bounds,
)

PR_TEXT = """MAIN:
  SETCOURSEGOAL
  LOOP 10 TIMES
  MONITOR EVA 3
  IF EVA 3 <= 1.0 THEN STOP
  LOOP EVA 3 TIMES
  LOOP 4 TIMES
  MOVE
"""


def test_spec_example_parses_to_the_expected_genome():
    g = parse_program(PR_TEXT)
    assert g.commands.tolist() == [
        [Op.SETCOURSEGOAL, 0, 0], [Op.LOOP_TIMES, 9, 0], [Op.MONITOR, 3, 0],
        [Op.IF_STOP, 3, 10], [Op.LOOP_EVA, 3, 0], [Op.LOOP_TIMES, 3, 0], [Op.MOVE, 0, 0],
    ]
    assert g.pointers.tolist() == [7, 7, 7]  # no handlers: all empty at the end
    assert format_program(g) == PR_TEXT


@pytest.mark.parametrize("name", strategies.names())
def test_reference_strategies_round_trip(name):
    g = strategies.load(name)
    text = format_program(g)
    assert format_program(parse_program(text)) == text
    assert parse_program(text) == g


def test_random_genomes_round_trip_through_text():
    batch = random_batch(np.random.default_rng(4), 300, 30)
    for i in range(len(batch)):
        g = batch.genome(i)
        text = format_program(g)
        again = parse_program(text)
        assert format_program(again) == text
        assert again.segments().main == g.segments().main
        assert np.array_equal(again.commands, g.canonical().commands)


def test_text_is_case_insensitive_with_comments_and_blank_lines():
    text = """
    # proportional reduction
    main:
        setcoursegoal      # face the goal
        loop   10 times

        Monitor Eva 3
        if eva 3<=1 then stop
        LOOP EVA 3 TIMES
        loop 4 times
        move
    """
    assert format_program(parse_program(text)) == PR_TEXT


def test_commands_before_any_header_are_the_main_program():
    assert format_program(parse_program("SETCOURSEGOAL\nMOVE\n")) == "MAIN:\n  SETCOURSEGOAL\n  MOVE\n"


def test_handler_sections_set_the_pointers_in_genome_order():
    text = "MAIN:\n  MOVE\nEVA 3 HANDLER:\n  TURNLEFT\n  MOVE\nEVA 0 HANDLER:\n  NOP\n"
    g = parse_program(text)
    assert g.pointers.tolist() == [3, 4, 1]  # EVA 0 at 3, EVA 1 absent (end), EVA 3 at 1
    seg = g.segments()
    assert seg.main == (0, 1)
    assert seg.handlers == {0: (3, 4), 1: (4, 4), 3: (1, 3)}
    assert format_program(g) == text


def test_empty_handler_section_is_the_same_as_none():
    text = "MAIN:\n  MOVE\nEVA 3 HANDLER:\nEVA 0 HANDLER:\n  NOP\n"
    g = parse_program(text)
    assert g.segments().handlers[0] == (1, 2)
    assert g.segments().handlers[3][0] == g.segments().handlers[3][1]
    assert format_program(g) == "MAIN:\n  MOVE\nEVA 0 HANDLER:\n  NOP\n"


@pytest.mark.parametrize(
    ("pointers", "main", "handlers"),
    [
        ([10, 10, 20], (0, 10), {0: (10, 10), 1: (10, 20), 3: (20, 30)}),  # equal: lower is empty
        ([5, 5, 5], (0, 5), {0: (5, 5), 1: (5, 5), 3: (5, 30)}),
        ([0, 30, 30], (0, 0), {0: (0, 30), 1: (30, 30), 3: (30, 30)}),  # pointer 0: empty main
        ([31, 31, 31], (0, 0), {0: (0, 0), 1: (0, 0), 3: (0, 30)}),  # read modulo L + 1
        ([-1, 12, 3], (0, 3), {0: (30, 30), 1: (12, 30), 3: (3, 12)}),
    ],
)
def test_layout_rule(pointers, main, handlers):
    g = Genome(np.zeros((30, 3), dtype=np.int64), pointers)
    seg = g.segments()
    assert seg.main == main
    assert seg.handlers == handlers


def test_segments_partition_the_genome():
    batch = random_batch(np.random.default_rng(8), 500, 20)
    main_end, start, end = segment_bounds(batch.pointers, batch.lengths)
    for i in range(len(batch)):
        covered = list(range(0, main_end[i]))
        for eva in (0, 1, 3):
            covered += list(range(start[i, eva], end[i, eva]))
        assert sorted(covered) == list(range(20))


def test_decode_reads_every_field_modulo_its_range():
    rng = np.random.default_rng(3)
    raw = rng.integers(-(2**62), 2**62, size=(50, 17, 3))
    pointers = rng.integers(-(2**62), 2**62, size=(50, 3))
    batch = GenomeBatch.uniform(raw, pointers)
    decoded = decode(batch)
    canon = DEFAULT_LANGUAGE.canonical_commands(raw)
    assert np.array_equal(decoded.ops, canon[..., 0])
    loops = canon[..., 0] == Op.LOOP_TIMES
    assert np.array_equal(decoded.argument[loops], canon[..., 1][loops] + 1)
    assert np.array_equal(decoded.argument[~loops], canon[..., 1][~loops])
    assert np.allclose(decoded.threshold, canon[..., 2] * 0.1)
    assert (canon >= 0).all()
    assert (canon[..., 0] < 11).all() and (canon[..., 1] < 10).all() and (canon[..., 2] <= 100).all()
    # The raw genome and its canonical form are the same program.
    assert format_program(batch.genome(0)) == format_program(batch.genome(0).canonical())


def test_padding_past_a_genomes_length_is_never_part_of_a_segment():
    short = parse_program("MOVE\nMOVE\n")
    batch = GenomeBatch.from_genomes([short, strategies.load("pr")])
    decoded = decode(batch)
    assert decoded.main_end[0] == 2
    assert (decoded.handler_end[0] <= 2).all()


@pytest.mark.parametrize(
    ("text", "line", "fragment"),
    [
        ("MAIN:\n  MOVE\n  JUMP\n", 3, "expected a command"),
        ("MAIN:\n  MONITOR EVA 7\n", 2, "EVA 7 does not exist"),
        ("MOVE\nLOOP 11 TIMES\n", 2, "LOOP count 11 out of range (expected 1-10)"),
        ("MOVE\nLOOP 0 TIMES\n", 2, "out of range"),
        ("IF EVA 3 <= 10.5 THEN STOP\n", 1, "threshold 10.5"),
        ("IF EVA 3 <= 0.05 THEN STOP\n", 1, "threshold 0.05"),
        ("MOVE\nEVA 3 HANDLER:\nMOVE\nEVA 3 HANDLER:\n", 4, "second EVA 3 HANDLER"),
        ("MOVE\nEVA 2 HANDLER:\n", 2, "EVA 2 has no interrupt handler"),
        ("MOVE\nMAIN:\n", 2, "MAIN: must be the first section"),
        ("MOVE\nPROGRAM:\n", 2, "expected a section header"),
        ("# nothing here\n", 1, "no commands"),
        ("", 1, "no commands"),
        ("IF EVA 3 <= THEN STOP\n", 1, "expected a command"),
    ],
)
def test_parse_errors_name_the_line_and_what_was_expected(text, line, fragment):
    with pytest.raises(ProgramSyntaxError) as info:
        parse_program(text, source="prog.mgp")
    message = str(info.value)
    assert message.startswith(f"prog.mgp:{line}: ")
    assert fragment in message
    assert "\n" not in message


def test_genome_equality_and_hash_follow_the_raw_fields():
    a = parse_program(PR_TEXT)
    b = parse_program(PR_TEXT)
    assert a == b and hash(a) == hash(b)
    c = Genome(a.commands, a.pointers + 8)  # same program (modulo 8), different raw genome
    assert c != a
    assert format_program(c) == format_program(a)
