"""The agent language: opcodes, the genome and its layout, and the program text format."""

from .genome import (
    DecodedBatch,
    Genome,
    GenomeBatch,
    Segments,
    behaviour_keys,
    decode,
    random_batch,
    random_genome,
    segment_bounds,
)
from .opcodes import (
    DEFAULT_LANGUAGE,
    EVA_COUNT,
    HANDLER_EVAS,
    OP_KEYWORD,
    OPCODE_COUNT,
    Language,
    Op,
)
from .text import ProgramSyntaxError, format_command, format_program, parse_program, read_program

__all__ = [
    "DEFAULT_LANGUAGE",
    "EVA_COUNT",
    "HANDLER_EVAS",
    "OPCODE_COUNT",
    "OP_KEYWORD",
    "DecodedBatch",
    "Genome",
    "GenomeBatch",
    "Language",
    "Op",
    "ProgramSyntaxError",
    "Segments",
    "behaviour_keys",
    "decode",
    "format_command",
    "format_program",
    "parse_program",
    "random_batch",
    "random_genome",
    "read_program",
    "segment_bounds",
]
