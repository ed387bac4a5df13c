"""Reading programs: the effective program, the strategy reader and its measures, the analyze command."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from conftest import program
from monitorgp import strategies
from monitorgp.language import format_program, parse_program, random_batch
from monitorgp.reading.program import describe, liveness, move_dependence, simplify
from monitorgp.reading.strategy import read_strategy
from monitorgp.sim import DEFAULT_PARAMS, SMALL_OBSTACLE, TEST_STREAM, evaluate, make_trials, trace

TRIALS = make_trials(3, 25, (1, 18), 1.0)
STEPS = 7  # column of "steps" in the measures


def behaviour(genome, trials=TRIALS):
    """Actions, positions and readings of every trial: what an observer of the robot sees."""
    out = []
    for t in trace(genome, trials):
        out.append([(e["op"], round(e["x"], 12), round(e["y"], 12), e["heading"], round(e.get("value", 0.0), 12))
                    for e in t.events if e["op"] in ("MOVE", "TURNLEFT", "TURNRIGHT", "SETCOURSEGOAL", "MONITOR")])
    return out


# ----------------------------------------------------------------------------- effective program


def test_exact_simplification_runs_the_same_commands_on_many_random_genomes():
    batch = random_batch(np.random.default_rng(11), 1500, 30)
    original = evaluate(batch, TRIALS).measures
    removed = 0
    for i in range(len(batch)):
        simple = simplify(batch.genome(i), "exact")
        assert np.array_equal(evaluate(simple, TRIALS).measures[0], original[i])  # steps included
        removed += 30 - simple.length
    assert removed / len(batch) > 20  # random genomes are mostly dead code


def test_readable_simplification_behaves_identically_unless_the_budget_binds():
    batch = random_batch(np.random.default_rng(12), 600, 30)
    original = evaluate(batch, TRIALS)
    checked = 0
    for i in range(len(batch)):
        if (original.measure("end_reason")[i] == 2).any():
            continue
        genome = batch.genome(i)
        simple = simplify(genome, "readable")
        measures = evaluate(simple, TRIALS).measures[0]
        assert np.allclose(np.delete(measures, STEPS, axis=1), np.delete(original.measures[i], STEPS, axis=1))
        if i < 150:
            assert behaviour(simple) == behaviour(genome)
        checked += 1
    assert checked > 500


def test_reference_strategies_are_already_effective():
    for name in strategies.names():
        assert describe(strategies.load(name)).removed == 0, name


def test_dead_code_of_each_kind_is_removed():
    text = (
        "MAIN:\n  NOP\n  SETCOURSEGOAL\n  ENABLE EVA 0\n  LOOP 1 TIMES\n  LOOP 10 TIMES\n  MONITOR EVA 3\n"
        "  IF EVA 3 <= 1.0 THEN STOP\n  LOOP EVA 3 TIMES\n  LOOP 4 TIMES\n  MOVE\n"
        "EVA 1 HANDLER:\n  TURNLEFT\n  MOVE\n"  # never enabled
        "EVA 0 HANDLER:\n  MOVE\n"  # enabled, but reaching the goal would be a hit: still live
    )
    simple = format_program(simplify(parse_program(text)))
    assert "EVA 1 HANDLER" not in simple and "NOP" not in simple and "LOOP 1 TIMES" not in simple
    assert "EVA 0 HANDLER" in simple and "ENABLE EVA 0" in simple
    assert format_program(simplify(parse_program(text), "exact")).count("NOP") == 1


def test_code_after_an_always_firing_stop_is_dead():
    g = parse_program(program("SETCOURSEGOAL; MOVE; IF EVA 1 <= 1.0 THEN STOP; MOVE; MONITOR EVA 3"))
    assert format_program(simplify(g)) == "MAIN:\n  SETCOURSEGOAL\n  MOVE\n  IF EVA 1 <= 1.0 THEN STOP\n"
    g = parse_program(program("SETCOURSEGOAL; IF EVA 3 <= 0.0 THEN STOP; MONITOR EVA 3; MOVE"))
    assert simplify(g).length == 2  # EVA 3 is never read before the test: it is 0 and stops


def test_loops_that_cannot_repeat_lose_their_bodies():
    g = parse_program(program("SETCOURSEGOAL; LOOP EVA 3 TIMES; MOVE; MONITOR EVA 3"))
    assert format_program(simplify(g)) == "MAIN:\n  SETCOURSEGOAL\n  LOOP EVA 3 TIMES\n"
    g = parse_program(program("MONITOR EVA 3; LOOP EVA 3 TIMES; MOVE"))
    assert simplify(g).length == 3  # read first: the loop can repeat


def test_a_handler_whose_only_trigger_is_inside_itself_is_dead():
    text = "MAIN:\n  ENABLE EVA 3\n  SETCOURSEGOAL\n  MOVE\nEVA 3 HANDLER:\n  MONITOR EVA 3\n  MOVE\n"
    live = liveness(parse_program(text))
    assert live.live_handlers == frozenset() and not live.reads_range
    assert "HANDLER" not in format_program(simplify(parse_program(text)))


def test_moves_scaled_or_gated_by_readings():
    kinds = lambda name: [m.kind for m in move_dependence(strategies.load(name))]  # noqa: E731
    assert kinds("pr") == ["scaled by a reading"]
    assert kinds("periodic") == ["gated by a reading"]
    assert set(kinds("blind")) == {"fixed"}
    assert kinds("dpr") == ["gated by a reading"] * 2 + ["scaled by a reading"]
    handler = parse_program("MAIN:\n  ENABLE EVA 3\n  MONITOR EVA 3\nEVA 3 HANDLER:\n  MOVE\n")
    assert [m.kind for m in move_dependence(handler)] == ["gated by a reading"]


# ----------------------------------------------------------------------------- the strategy reader

CONDITIONS = [(0.2, (2, 10)), (1.0, (2, 10)), (0.0, (1, 4)), (3.0, (15, 18))]


@pytest.mark.parametrize(("w", "distance"), CONDITIONS)
@pytest.mark.parametrize(
    ("name", "expected", "constants"),
    [
        ("pr", ["PR"], {"c": 0.4}),
        ("dpr", ["DPR"], {"c": 0.3, "b": 0.2}),
        ("pr2", ["PR²"], {"c": 0.1}),
        ("periodic", ["periodic"], {"distance": 0.5}),
        ("check", ["check"], {}),
        ("monitor_once", ["monitors once", "PR"], {"c": 0.8}),
        ("blind", ["no monitoring"], {}),
        ("nothing", ["no monitoring"], {}),
        ("pass_beside", ["no monitoring", "passes beside"], {}),
    ],
)
def test_each_reference_strategy_is_read_as_what_it_is(w, distance, name, expected, constants):
    # The shipped check and pass_beside are written for the small obstacle (their files say so).
    sim = SMALL_OBSTACLE if name in ("check", "pass_beside") else DEFAULT_PARAMS
    reading = read_strategy(strategies.load(name), make_trials(7, 40, distance, w, sim, stream=TEST_STREAM), sim)
    assert reading.families == expected
    for label in reading.labels:
        assert label.confidence >= 0.9
        for key, value in constants.items():
            if key in label.constants:
                assert label.constants[key] == pytest.approx(value, abs=0.011)


def read(text, w=0.2, distance=(2, 10), count=40):
    return read_strategy(parse_program(text), make_trials(5, count, distance, w, stream=TEST_STREAM))


def test_extra_fixed_moves_make_dpr():
    r = read(program("SETCOURSEGOAL; LOOP 10 TIMES; MONITOR EVA 3; IF EVA 3 <= 1.5 THEN STOP; "
                     "MOVE; MOVE; MOVE; LOOP EVA 3 TIMES; LOOP 5 TIMES; MOVE"))
    (label,) = r.labels
    assert label.family == "DPR"
    assert label.constants["c"] == pytest.approx(0.5, abs=0.01) and label.constants["b"] == pytest.approx(0.3, abs=0.01)


def test_nested_reading_loops_make_squared_reduction_even_with_a_fixed_part():
    r = read(program("SETCOURSEGOAL; LOOP 10 TIMES; MONITOR EVA 3; IF EVA 3 <= 1.0 THEN STOP; "
                     "MOVE; MOVE; LOOP EVA 3 TIMES; LOOP EVA 3 TIMES; MOVE"), distance=(1, 4))
    assert r.families == ["PR²"]
    assert r.labels[0].constants["c"] == pytest.approx(0.1, abs=0.01)


def test_dead_handlers_do_not_change_the_reading():
    text = ("MAIN:\n  SETCOURSEGOAL\n  LOOP 10 TIMES\n  MONITOR EVA 3\n  IF EVA 3 <= 1.0 THEN STOP\n"
            "  LOOP EVA 3 TIMES\n  LOOP 6 TIMES\n  MOVE\n"
            "EVA 3 HANDLER:\n  TURNLEFT\n  LOOP 10 TIMES\n  MOVE\nEVA 1 HANDLER:\n  MOVE\n")
    r = read(text)
    assert r.families == ["PR"] and r.labels[0].constants["c"] == pytest.approx(0.6, abs=0.01)
    assert "HANDLER" not in r.effective_program


def test_proportional_reduction_inside_an_interrupt_handler():
    text = ("MAIN:\n  SETCOURSEGOAL\n  ENABLE EVA 3\n  LOOP 10 TIMES\n  MONITOR EVA 3\n"
            "EVA 3 HANDLER:\n  IF EVA 3 <= 1.0 THEN STOP\n  LOOP EVA 3 TIMES\n  LOOP 5 TIMES\n  MOVE\n")
    r = read(text)
    assert r.families == ["PR"] and r.labels[0].constants["c"] == pytest.approx(0.5, abs=0.01)


def test_an_occasional_extra_move_lowers_confidence_not_the_constant():
    # An outer LOOP 2 adds one MOVE every second reading: the law still holds within one step.
    r = read(program("SETCOURSEGOAL; LOOP 5 TIMES; MOVE; LOOP 2 TIMES; MONITOR EVA 3; "
                     "IF EVA 3 <= 1.0 THEN STOP; LOOP EVA 3 TIMES; LOOP 4 TIMES; MOVE"))
    assert r.families[0] == "PR" and r.labels[0].constants["c"] == pytest.approx(0.4, abs=0.02)


ASIDE_THEN_HANDLER = ("MAIN:\n  ENABLE EVA 3\n  LOOP 10 TIMES\n  LOOP 3 TIMES\n  SETCOURSEGOAL\n  TURNLEFT\n"
                      "  MONITOR EVA 3\n"
                      "EVA 3 HANDLER:\n  IF EVA 3 <= 0.6 THEN STOP\n  SETCOURSEGOAL\n  LOOP EVA 3 TIMES\n"
                      "  LOOP 3 TIMES\n  MOVE\n")


@pytest.mark.parametrize("distance", [(1, 4), (2, 10), (15, 18)])
def test_reduction_by_a_reading_taken_45_degrees_aside_from_the_handler(distance):
    # The paper study's w = 0.2, 15–18 winner reads 45° aside, turns to the goal and moves by the
    # reading, partly in the EVA 3 handler: proportional reduction in units of that reading.
    r = read(ASIDE_THEN_HANDLER, distance=distance)
    assert r.families == ["PR"] and r.labels[0].constants["c"] == pytest.approx(0.3, abs=0.01)
    assert {reading.aim for reading in r.readings} == {1}


def test_reduction_by_a_reading_45_degrees_aside_in_the_main_program_with_a_fixed_part():
    r = read(program("LOOP 10 TIMES; LOOP 3 TIMES; SETCOURSEGOAL; TURNRIGHT; MONITOR EVA 3; "
                     "IF EVA 3 <= 0.6 THEN STOP; SETCOURSEGOAL; MOVE; MOVE; LOOP EVA 3 TIMES; LOOP 4 TIMES; MOVE"))
    (label,) = r.labels
    assert label.family == "DPR" and {reading.aim for reading in r.readings} == {-1}
    assert label.constants["c"] == pytest.approx(0.4, abs=0.01) and label.constants["b"] == pytest.approx(0.2, abs=0.01)


def test_readings_further_aside_than_45_degrees_are_not_a_law():
    # 90° aside the sensor ranges the side, not the goal: no movement law is read from it.
    r = read(program("LOOP 10 TIMES; LOOP 3 TIMES; SETCOURSEGOAL; TURNLEFT; TURNLEFT; MONITOR EVA 3; "
                     "IF EVA 3 <= 0.6 THEN STOP; SETCOURSEGOAL; LOOP EVA 3 TIMES; LOOP 3 TIMES; MOVE"))
    assert not {"PR", "DPR", "PR²"} & set(r.families)


def test_check_through_the_handler_looking_aside():
    text = ("MAIN:\n  ENABLE EVA 3\n  SETCOURSEGOAL\n  LOOP 10 TIMES\n  LOOP 10 TIMES\n  TURNRIGHT\n"
            "  MONITOR EVA 3\n  SETCOURSEGOAL\n  MOVE\n  MOVE\n  MOVE\n"
            "EVA 3 HANDLER:\n  IF EVA 3 <= 9.6 THEN STOP\n")
    assert read(text, w=3.0).families == ["check"]


def test_single_reading_then_fixed_move_is_monitors_once_only():
    r = read(program("SETCOURSEGOAL; MONITOR EVA 3; IF EVA 3 <= 3.0 THEN STOP; LOOP 10 TIMES; MOVE"))
    assert r.families == ["monitors once"]


def test_measures_of_the_reading():
    r = read_strategy(strategies.load("pr"), make_trials(2, 30, (2, 10), 0.2, stream=TEST_STREAM))
    assert r.measures["pr_constant"] == pytest.approx(0.4)
    assert 0.9 < r.measures["pr_share"] <= 1.0
    assert r.measures["monitor_cost"] == pytest.approx(DEFAULT_PARAMS.monitor_cost * r.measures["readings"])


# ----------------------------------------------------------------------------- the analyze command


def command(*args):
    exe = os.path.join(os.path.dirname(sys.executable), "monitorgp")
    return [exe, *args] if os.path.exists(exe) else [sys.executable, "-m", "monitorgp", *args]


def test_analyze_command(tmp_path):
    done = subprocess.run(command("analyze", "pr", "--noise", "0.2", "--distance", "2-10"),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0
    assert done.stdout.startswith("strategy: PR(0.40)") and "effective program" in done.stdout
    assert "PR constant 0.40" in done.stdout
    import json

    done = subprocess.run(command("analyze", "monitor_once", "--json"), capture_output=True, text=True, timeout=120)
    data = json.loads(done.stdout)
    assert [label["family"] for label in data["labels"]] == ["monitors once", "PR"]
    blind = json.loads(subprocess.run(command("analyze", "blind", "--json"), capture_output=True, text=True).stdout)
    assert blind["measures"]["pr_constant"] is None
