"""Property tests: any genome runs within the budget; text round trips preserve behaviour."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from monitorgp.language import Genome, format_program, parse_program
from monitorgp.sim import DEFAULT_PARAMS, evaluate, make_trials

INT64 = st.integers(min_value=-(2**63), max_value=2**63 - 1)
TRIALS = make_trials(21, 6, (1, 18), 1.0)


@st.composite
def genomes(draw, max_length=64):
    length = draw(st.integers(1, max_length))
    commands = draw(arrays(np.int64, (length, 3), elements=INT64))
    pointers = draw(arrays(np.int64, (3,), elements=INT64))
    return Genome(commands, pointers)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(genomes())
def test_any_genome_runs_within_the_budget(genome):
    result = evaluate(genome, TRIALS)
    steps = result.measure("steps")
    assert (steps <= DEFAULT_PARAMS.step_budget).all()
    assert np.isfinite(result.measures).all()
    assert (result.measure("hits") >= 0).all()
    assert (result.measure("energy") >= 0).all()
    assert (result.measure("final_distance") >= 0).all()
    # Each hit costs 1000 and the closeness reward is at most 500: fitness is bounded.
    assert (result.measure("fitness") <= 1500).all()


@settings(max_examples=300, deadline=None)
@given(genomes(max_length=40))
def test_text_round_trip_preserves_text_and_behaviour(genome):
    text = format_program(genome)
    again = parse_program(text)
    assert format_program(again) == text
    a = evaluate(genome, TRIALS).measures
    b = evaluate(again, TRIALS).measures
    assert np.array_equal(a, b)
