"""Shared helpers: run a small program text on hand-placed trials and look at its trace."""

from __future__ import annotations

import pytest

from monitorgp.language import parse_program
from monitorgp.sim import DEFAULT_PARAMS, fixed_trials, place_pairs, trace


def program(source: str) -> str:
    """Program text from a compact form: commands separated by ';'."""
    return "\n".join(part.strip() for part in source.split(";")) + "\n"


def run(source, distances=5.0, faces=0, headings=None, noise=0.0, normals=None, params=DEFAULT_PARAMS):
    """Trace ``source`` (compact or full text) on trials placed at ``distances``."""
    text = program(source) if ";" in source else source
    genome = parse_program(text)
    trials = fixed_trials(place_pairs(distances, faces, headings, params), noise, normals, params)
    return trace(genome, trials, params)


def ops(trial) -> list[str]:
    return [e["command"] for e in trial.events]


@pytest.fixture
def runner():
    return run


@pytest.fixture(scope="session")
def atlas_store(tmp_path_factory):
    """A tiny study with yardsticks and a tiny strategy atlas (tests/tiny_atlas.py), built once."""
    from tiny_atlas import build_atlas_store

    return build_atlas_store(tmp_path_factory.mktemp("atlas") / "a.db")
