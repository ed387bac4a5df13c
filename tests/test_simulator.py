"""Semantics of every command, loops, interrupts, hits, geometry, the sensor and the fitness."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import ops, program, run
from monitorgp.language import parse_program, random_batch
from monitorgp.sim import (
    DEFAULT_PARAMS,
    MEASURE_NAMES,
    SMALL_OBSTACLE,
    SimParams,
    Trials,
    evaluate,
    fixed_trials,
    make_trials,
    place_pairs,
)

FACES = [0, 1, 2, 3]


# ----------------------------------------------------------------------------- actions


@pytest.mark.parametrize("face", FACES)
def test_move_goes_one_step_along_the_heading(face):
    (t,) = run("SETCOURSEGOAL; MOVE", distances=5.0, faces=face, headings=0)
    assert t.measures["final_distance"] == pytest.approx(4.9, abs=1e-12)
    assert t.measures["energy"] == pytest.approx(1.0)
    assert t.measures["steps"] == 2
    assert t.measures["moves"] == 1


@pytest.mark.parametrize("face", FACES)
@pytest.mark.parametrize("start_heading", range(8))
def test_setcoursegoal_faces_the_goal_from_any_heading(face, start_heading):
    (t,) = run("SETCOURSEGOAL", faces=face, headings=start_heading)
    assert t.events[0]["heading"] == t.goal_direction == (2 * face + 4) % 8


def test_turns_rotate_by_45_degrees_and_cost_energy():
    (t,) = run("TURNLEFT; TURNLEFT; TURNRIGHT", headings=7)
    assert [e["heading"] for e in t.events] == [0, 1, 0]
    assert t.measures["energy"] == pytest.approx(1.5)


def test_a_diagonal_move_has_the_step_length():
    (t,) = run("TURNLEFT; MOVE", distances=5.0, faces=0, headings=0)
    start = np.array(t.start)
    end = np.array([t.events[-1]["x"], t.events[-1]["y"]])
    assert np.linalg.norm(end - start) == pytest.approx(0.1, abs=1e-12)
    assert t.events[-1]["heading"] == 1


@pytest.mark.parametrize("face", FACES)
def test_rounding_forty_moves_of_a_tenth_from_ten_read_as_six(face):
    # 40 MOVEs then a noise-free reading: floor(6.0) must be 6, and IF EVA 3 <= 6.0 must fire.
    text = program("SETCOURSEGOAL; " + "MOVE; " * 40 + "MONITOR EVA 3; LOOP EVA 3 TIMES; MOVE")
    (t,) = run(text, distances=10.0, faces=face)
    assert t.monitoring_points[0]["value"] == pytest.approx(6.0, abs=1e-12)
    assert t.measures["moves"] == 46
    (t,) = run(program("SETCOURSEGOAL; " + "MOVE; " * 40 + "MONITOR EVA 3; IF EVA 3 <= 6.0 THEN STOP; MOVE"),
               distances=10.0, faces=face)
    assert t.measures["end_reason"] == "stop"


def test_moving_the_whole_distance_in_steps_touches_without_overshoot():
    # 60 MOVEs from 6.0: the last one ends exactly at the face: one hit, distance 0.
    (t,) = run("SETCOURSEGOAL; LOOP 10 TIMES; LOOP 6 TIMES; MOVE", distances=6.0)
    assert t.measures["hits"] == 1
    assert t.measures["final_distance"] == pytest.approx(0.0, abs=1e-9)


# ----------------------------------------------------------------------------- sensor


@pytest.mark.parametrize("face", FACES)
def test_noise_free_reading_is_the_true_distance(face):
    (t,) = run("SETCOURSEGOAL; MONITOR EVA 3", distances=3.7, faces=face)
    assert t.monitoring_points[0]["value"] == pytest.approx(3.7, abs=1e-12)
    assert t.measures["monitor_cost"] == DEFAULT_PARAMS.monitor_cost == 20
    assert t.measures["readings"] == 1


def test_reading_with_nothing_ahead_is_the_sensor_range_even_with_noise():
    (t,) = run("SETCOURSEGOAL; TURNLEFT; TURNLEFT; MONITOR EVA 3", noise=5.0, normals=[[3.0]])
    assert t.monitoring_points[0]["value"] == DEFAULT_PARAMS.sensor_range


def test_diagonal_ray_sees_the_obstacle_only_close_to_the_face():
    # On the 1 × 1 obstacle with the goal in the middle of its face, the diagonal ray meets the face
    # only within 0.5 of it (tests/test_model.py covers goals off the middle).
    near, far = run("SETCOURSEGOAL; TURNLEFT; MONITOR EVA 3", distances=[0.3, 0.7], params=SMALL_OBSTACLE)
    assert near.monitoring_points[0]["value"] == pytest.approx(0.3 * math.sqrt(2), abs=1e-12)
    assert far.monitoring_points[0]["value"] == DEFAULT_PARAMS.sensor_range


def test_kth_reading_uses_the_kth_normal_of_its_trial():
    normals = np.array([[0.5, -1.0, 2.0], [1.5, 0.0, -0.3]])
    w, d = 0.2, np.array([4.0, 6.0])
    traced = run("SETCOURSEGOAL; MONITOR EVA 3; MONITOR EVA 3; MONITOR EVA 3",
                 distances=d, noise=w, normals=normals)
    for i, t in enumerate(traced):
        values = [p["value"] for p in t.monitoring_points]
        assert values == pytest.approx(list(d[i] + np.sqrt(w * d[i]) * normals[i]), abs=1e-12)


def test_reading_is_clamped_at_zero():
    (t,) = run("SETCOURSEGOAL; MONITOR EVA 3", distances=1.0, noise=1.0, normals=[[-5.0]])
    assert t.monitoring_points[0]["value"] == 0.0


def test_monitor_of_other_evas_costs_energy_but_reads_nothing():
    (t,) = run("MONITOR EVA 0; MONITOR EVA 1; MONITOR EVA 2; LOOP EVA 3 TIMES; MOVE")
    assert t.measures["monitor_cost"] == 3 * DEFAULT_PARAMS.monitor_cost
    assert t.measures["readings"] == 0
    assert t.measures["moves"] == 0  # EVA 3 was never read: LOOP EVA 3 repeats 0 times


@pytest.mark.parametrize(("w", "t_true"), [(0.2, 5.0), (1.0, 8.0), (3.0, 12.0)])
def test_sensor_mean_and_variance_match_w_times_distance(w, t_true):
    params = DEFAULT_PARAMS
    trials = make_trials(11, 60, (t_true, t_true), w, params)
    traced = run_many("SETCOURSEGOAL; LOOP 10 TIMES; LOOP 10 TIMES; MONITOR EVA 3", trials)
    readings = np.array([p["value"] for t in traced for p in t.monitoring_points])
    assert len(readings) == 6000
    n = len(readings)
    sd = math.sqrt(w * t_true)
    assert abs(readings.mean() - t_true) < 4 * sd / math.sqrt(n)
    # The sample variance of n normals has sd ≈ var·sqrt(2/n); clamping at 0 is negligible here.
    assert abs(readings.var(ddof=1) - w * t_true) < 4 * w * t_true * math.sqrt(2 / n)


def run_many(source, trials):
    from monitorgp.sim import trace

    return trace(parse_program(program(source)), trials)


# ----------------------------------------------------------------------------- loops


def test_loop_k_times_repeats_its_body():
    (t,) = run("LOOP 3 TIMES; MOVE")
    assert t.measures["moves"] == 3
    assert t.measures["steps"] == 4  # the header once, the body three times


def test_nested_loops_are_nested_suffixes():
    (t,) = run("LOOP 3 TIMES; LOOP 4 TIMES; MOVE")
    assert t.measures["moves"] == 12
    assert t.measures["steps"] == 1 + 3 * (1 + 4)


def test_a_loop_body_runs_to_the_end_of_its_segment_only():
    text = "MAIN:\n LOOP 2 TIMES\n TURNLEFT\nEVA 3 HANDLER:\n MOVE\n MOVE\n"
    (t,) = run(text)
    assert ops(t) == ["LOOP 2 TIMES", "TURNLEFT", "TURNLEFT"]


def test_loop_eva_uses_floor_of_the_reading():
    (t,) = run("SETCOURSEGOAL; MONITOR EVA 3; LOOP EVA 3 TIMES; MOVE", distances=3.99)
    assert t.measures["moves"] == 3


def test_loop_eva_before_any_reading_skips_its_body():
    (t,) = run("LOOP EVA 3 TIMES; MOVE; MOVE")
    assert t.measures["moves"] == 0
    assert t.measures["steps"] == 1


def test_loop_eva_is_capped():
    params = SimParams(sensor_range=400.0, step_budget=1000)
    (t,) = run("SETCOURSEGOAL; MONITOR EVA 3; LOOP EVA 3 TIMES; MOVE", distances=250.0, params=params)
    assert t.monitoring_points[0]["value"] == pytest.approx(250.0)
    assert t.measures["moves"] == params.loop_eva_cap


def test_squared_reduction_nests_two_reading_loops():
    (t,) = run("SETCOURSEGOAL; MONITOR EVA 3; LOOP EVA 3 TIMES; LOOP EVA 3 TIMES; MOVE", distances=3.5)
    assert t.measures["moves"] == 9


def test_loop_eva_of_the_goal_direction_and_of_contact():
    (t,) = run("LOOP EVA 2 TIMES; NOP", faces=0)  # goal direction 4 (towards -x)
    assert t.measures["steps"] == 1 + 4
    (t,) = run("LOOP EVA 1 TIMES; NOP")
    assert t.measures["steps"] == 1


def test_outer_loop_repeats_after_a_zero_count_inner_loop():
    # Each outer iteration: one header of the never-iterating LOOP EVA 3 (no reading yet).
    (t,) = run("LOOP 5 TIMES; TURNLEFT; LOOP EVA 3 TIMES; MOVE")
    assert t.measures["moves"] == 0
    assert t.measures["steps"] == 1 + 5 * 2


def test_proportional_reduction_distance_counts_only_reading_loops():
    (t,) = run("SETCOURSEGOAL; MOVE; MONITOR EVA 3; LOOP EVA 3 TIMES; LOOP 2 TIMES; MOVE", distances=5.0)
    assert t.measures["moves"] == 1 + 2 * 4
    assert t.measures["distance_travelled"] == pytest.approx(0.9)
    assert t.measures["pr_distance"] == pytest.approx(0.8)
    assert t.measures["pr_units"] == 4  # floor(4.9)


def test_pr_units_count_only_readings_followed_by_pr_moves():
    from monitorgp import strategies
    from monitorgp.sim import make_trials, trace

    for t in trace(strategies.load("pr"), make_trials(2, 20, (2, 10), 0.2)):
        used = [p for p in t.monitoring_points if p["value"] > 1.0]  # the others stop the trial
        if t.measures["hits"] == 0:
            assert t.measures["pr_units"] == sum(math.floor(p["value"]) for p in used)
            assert t.measures["pr_distance"] == pytest.approx(0.4 * t.measures["pr_units"])


# ----------------------------------------------------------------------------- stopping


def test_if_stop_is_inclusive_and_robust():
    (t,) = run("SETCOURSEGOAL; MONITOR EVA 3; IF EVA 3 <= 1.0 THEN STOP; MOVE", distances=1.0)
    assert t.measures["end_reason"] == "stop"
    assert t.measures["moves"] == 0
    (t,) = run("SETCOURSEGOAL; MONITOR EVA 3; IF EVA 3 <= 0.9 THEN STOP; MOVE", distances=1.0)
    assert t.measures["end_reason"] == "end"
    assert t.measures["moves"] == 1


def test_if_on_unread_eva3_stops_at_once():
    (t,) = run("IF EVA 3 <= 0.0 THEN STOP; MOVE")
    assert t.measures["end_reason"] == "stop"
    assert t.measures["steps"] == 1


def test_the_step_budget_ends_a_trial():
    (t,) = run("LOOP 10 TIMES; LOOP 10 TIMES; LOOP 10 TIMES; TURNLEFT")
    assert t.measures["steps"] == DEFAULT_PARAMS.step_budget
    assert t.measures["end_reason"] == "budget"
    params = SimParams(step_budget=7)
    (t,) = run("LOOP 10 TIMES; TURNLEFT", params=params)
    assert t.measures["steps"] == 7


def test_main_program_runs_once():
    (t,) = run("SETCOURSEGOAL; MOVE; MOVE")
    assert t.measures["end_reason"] == "end"
    assert t.measures["moves"] == 2


def test_empty_main_program_does_nothing():
    text = "MAIN:\nEVA 3 HANDLER:\n MOVE\n"
    (t,) = run(text, distances=2.0)
    assert t.measures["steps"] == 0
    assert t.measures["fitness"] == pytest.approx(1000 + 500 * math.exp(-2.0))


# ----------------------------------------------------------------------------- contact and hits


def test_move_into_the_obstacle_stops_at_contact_and_counts_one_hit():
    (t,) = run("SETCOURSEGOAL; MOVE; MOVE; MOVE; MOVE", distances=0.25)
    distances = [np.hypot(e["x"] - t.goal[0], e["y"] - t.goal[1]) for e in t.events[1:]]
    assert distances == pytest.approx([0.15, 0.05, 0.0, 0.0], abs=1e-12)
    assert t.measures["hits"] == 1  # pressing on while touching is no new hit
    assert t.measures["energy"] == pytest.approx(2.5)  # ...but still costs energy
    assert t.measures["fitness"] == pytest.approx(1000 + 500 - 2.5 - 1000)


def test_each_new_contact_is_a_hit():
    text = "SETCOURSEGOAL; MOVE; TURNLEFT; TURNLEFT; TURNLEFT; TURNLEFT; MOVE; TURNLEFT; TURNLEFT; TURNLEFT; TURNLEFT; MOVE"
    (t,) = run(text, distances=0.05)
    assert t.measures["hits"] == 2


def test_sliding_along_a_face_keeps_contact_without_new_hits():
    (t,) = run("SETCOURSEGOAL; MOVE; TURNLEFT; TURNLEFT; MOVE; MOVE", distances=0.05)
    assert t.measures["hits"] == 1
    assert t.measures["distance_travelled"] == pytest.approx(0.25)


def test_passing_beside_the_obstacle_is_no_hit():
    (t,) = run(program("SETCOURSEGOAL; TURNLEFT; TURNLEFT; " + "MOVE; " * 6 +
                       "TURNRIGHT; TURNRIGHT; LOOP 10 TIMES; LOOP 5 TIMES; MOVE"), distances=2.0,
               params=SMALL_OBSTACLE)
    assert t.measures["hits"] == 0
    assert t.measures["distance_travelled"] == pytest.approx(5.6)


def test_grazing_a_corner_diagonally_is_no_hit():
    # From (1.0, 0.0) heading 225° the path passes exactly through the corner (0.5, -0.5).
    trials = fixed_trials(place_pairs([0.5], [0], [5], SMALL_OBSTACLE), params=SMALL_OBSTACLE)
    from monitorgp.sim import trace

    (t,) = trace(parse_program(program("LOOP 10 TIMES; MOVE")), trials, SMALL_OBSTACLE)
    assert t.measures["hits"] == 0
    assert t.measures["distance_travelled"] == pytest.approx(1.0)


def test_reached_flag_only_on_contact_near_the_goal():
    text = "ENABLE EVA 0; SETCOURSEGOAL; MOVE; TURNLEFT; TURNLEFT; MOVE\nEVA 0 HANDLER:\n MONITOR EVA 0\n"
    (t,) = run(text.replace("; ", "\n"), distances=0.05)
    values = [e["value"] for e in t.events if e["command"] == "MONITOR EVA 0"]
    assert values == [1.0, 0.0]  # reached on contact at the goal, lost after sliding 0.1 away


# ----------------------------------------------------------------------------- interrupts

HANDLER3 = "MAIN:\n{main}\nEVA 3 HANDLER:\n{handler}\n"


def with_handler(main, handler, eva=3):
    return f"MAIN:\n{program(main)}EVA {eva} HANDLER:\n{program(handler)}"


def test_handlers_are_disabled_at_the_start():
    (t,) = run(with_handler("SETCOURSEGOAL; MONITOR EVA 3", "MOVE"))
    assert t.measures["moves"] == 0


def test_enabled_handler_runs_after_the_command_and_returns():
    (t,) = run(with_handler("ENABLE EVA 3; SETCOURSEGOAL; MONITOR EVA 3; TURNLEFT", "MOVE; MOVE"))
    assert ops(t) == ["ENABLE EVA 3", "SETCOURSEGOAL", "MONITOR EVA 3", "MOVE", "MOVE", "TURNLEFT"]
    assert [e["segment"] for e in t.events] == ["main"] * 3 + ["EVA 3 handler"] * 2 + ["main"]


def test_disable_turns_a_handler_off():
    (t,) = run(with_handler("ENABLE EVA 3; DISABLE EVA 3; MONITOR EVA 3", "MOVE"))
    assert t.measures["moves"] == 0


def test_a_change_while_disabled_is_not_remembered():
    (t,) = run(with_handler("SETCOURSEGOAL; MONITOR EVA 3; ENABLE EVA 3; NOP", "MOVE"))
    assert t.measures["moves"] == 0


def test_an_unchanged_value_raises_no_interrupt():
    # w = 0 and the robot does not move: the second reading equals the first.
    (t,) = run(with_handler("SETCOURSEGOAL; MONITOR EVA 3; ENABLE EVA 3; MONITOR EVA 3", "MOVE"))
    assert t.measures["moves"] == 0


def test_changes_during_a_handler_are_served_after_it_without_reentry():
    # Run 1 of the handler reads 50 (nothing ahead after a turn): a change, remembered, served
    # after run 1 returns; run 2 reads 50 again: no change, so no run 3.
    (t,) = run(with_handler("ENABLE EVA 3; SETCOURSEGOAL; MONITOR EVA 3", "TURNLEFT; MONITOR EVA 3; NOP"))
    assert ops(t) == ["ENABLE EVA 3", "SETCOURSEGOAL", "MONITOR EVA 3",
                      "TURNLEFT", "MONITOR EVA 3", "NOP", "TURNLEFT", "MONITOR EVA 3", "NOP"]


def test_simultaneous_changes_are_served_in_eva_order():
    text = ("MAIN:\n ENABLE EVA 1\n ENABLE EVA 0\n SETCOURSEGOAL\n MOVE\n"
            "EVA 1 HANDLER:\n TURNRIGHT\nEVA 0 HANDLER:\n TURNLEFT\n")
    (t,) = run(text, distances=0.05)  # the MOVE touches the goal: EVA 0 and EVA 1 both change
    assert ops(t)[-2:] == ["TURNLEFT", "TURNRIGHT"]
    assert [e["segment"] for e in t.events][-2:] == ["EVA 0 handler", "EVA 1 handler"]


def test_stop_in_a_handler_ends_the_trial():
    (t,) = run(with_handler("ENABLE EVA 3; SETCOURSEGOAL; LOOP 5 TIMES; MONITOR EVA 3; MOVE",
                            "IF EVA 3 <= 4.8 THEN STOP"), distances=5.0)
    assert t.measures["end_reason"] == "stop"
    assert t.measures["moves"] == 2  # readings 5.0, 4.9 (go on), 4.8 (stop)


def test_handler_loops_use_their_own_stack():
    (t,) = run(with_handler("ENABLE EVA 3; SETCOURSEGOAL; LOOP 2 TIMES; MONITOR EVA 3; TURNLEFT",
                            "LOOP 2 TIMES; MOVE"), distances=5.0)
    # Main's loop runs twice; the first reading (5.0) changes EVA 3, the second (50, after the
    # turn) too: the handler runs twice, two MOVEs each, and main's loop is not disturbed.
    assert t.measures["moves"] == 4
    assert ops(t).count("TURNLEFT") == 2


def test_interrupt_after_the_last_main_command_runs_before_the_end():
    (t,) = run(with_handler("ENABLE EVA 3; MONITOR EVA 3", "TURNLEFT"))
    assert ops(t)[-1] == "TURNLEFT"


# ----------------------------------------------------------------------------- fitness


def test_fitness_formula():
    (t,) = run("SETCOURSEGOAL; MONITOR EVA 3; LOOP EVA 3 TIMES; LOOP 5 TIMES; MOVE", distances=4.3)
    m = t.measures
    assert m["final_distance"] == pytest.approx(4.3 - 2.0)
    expected = 1000 + 500 * math.exp(-m["final_distance"]) - m["energy"] - 1000 * m["hits"]
    assert m["fitness"] == pytest.approx(expected)
    assert m["energy"] == pytest.approx(0.5 + DEFAULT_PARAMS.monitor_cost + 20 * 0.5)


def test_fitness_parameters_are_configurable():
    params = SimParams(closeness_scale=3.0, monitor_cost=2.0, base_reward=0.0)
    (t,) = run("SETCOURSEGOAL; MONITOR EVA 3", distances=3.0, params=params)
    assert t.measures["fitness"] == pytest.approx(500 * math.exp(-1.0) - 2.5)


def test_mean_fitness_is_the_mean_over_trials():
    trials = make_trials(3, 15, (2, 10), 0.2)
    genome = parse_program(program("SETCOURSEGOAL; MONITOR EVA 3; LOOP EVA 3 TIMES; LOOP 6 TIMES; MOVE"))
    result = evaluate(genome, trials)
    assert result.fitness[0] == pytest.approx(result.measure("fitness")[0].mean())


# ----------------------------------------------------------------------------- determinism


def test_same_seed_same_trials_and_streams_are_prefix_stable():
    a = make_trials(5, 15, (2, 10), 0.2)
    b = make_trials(5, 30, (2, 10), 0.2)
    assert np.array_equal(a.pairs.start_x, b.pairs.start_x[:15])
    assert np.array_equal(a.normals, b.normals[:15])
    c = make_trials(6, 15, (2, 10), 0.2)
    assert not np.array_equal(a.normals, c.normals)


@pytest.mark.parametrize("seed", [0, 5, 2**32 - 1, 2**32, 2**40 + 7, 2**63 - 1])
def test_pairs_and_noise_are_numpys_draws_from_each_pairs_seed_sequence(seed):
    """The seeding done for all pairs at once (world.generator_states) is numpy's SeedSequence and
    PCG64 seeding word for word: every pair and every reading error is what a generator made
    from the pair's own SeedSequence draws, on seeds of one and two words, streams and offsets."""
    from monitorgp.sim import world

    for domain, stream, first in ((1, 0, 0), (2, 3, 17), (2, 1_000_370, 4999)):
        states = world.generator_states(seed, domain, stream, first, 12)
        for k, (value, increment) in enumerate(states):
            expected = np.random.PCG64(np.random.SeedSequence([seed, domain, stream, first + k])).state["state"]
            assert (value, increment) == (expected["state"], expected["inc"])
    trials = make_trials(seed, 6, (1, 4), 0.5, stream=2, first=40)
    for i in range(6):
        rng = np.random.default_rng(np.random.SeedSequence([seed, 1, 2, 40 + i]))
        distance, face, heading = rng.uniform(1, 4), rng.integers(0, 4), rng.integers(0, 8)
        assert trials.pairs.start_distance[i] == distance and trials.pairs.heading[i] == heading
        assert trials.pairs.goal_direction[i] == (2 * face + 4) % 8
        errors = np.random.default_rng(np.random.SeedSequence([seed, 2, 2, 40 + i])).standard_normal(1000)
        assert np.array_equal(trials.normals[i], errors[: trials.normals.shape[1]])
        assert np.array_equal(trials.rows(i, i + 1).widened().normals[0], errors)


@pytest.mark.parametrize("noise", [2.0, 0.0])
def test_a_trial_that_reads_more_often_than_its_first_errors_reads_the_same_numbers(noise):
    """Trials are drawn with the errors of their first readings only; a trial that reads more (a
    program that reads 100 times from where it stands) has its errors drawn in full when it needs
    them, and every measure is what the full table gives, in evaluate, trace and the policy hook.
    Without noise no error is needed, however often it reads."""
    from monitorgp.sim import NOISE_WIDTH, run_policy, trace

    genome = parse_program(program("SETCOURSEGOAL; LOOP 10 TIMES; LOOP 10 TIMES; MONITOR EVA 3; NOP"))
    drawn = make_trials(4, 8, (3, 9), noise)
    assert not drawn.complete and drawn.normals.shape[1] == NOISE_WIDTH
    full = fixed_trials(drawn.pairs, noise, make_trials(4, 8, (3, 9), noise).widened().normals)
    expected = evaluate(genome, full).measures
    assert (expected[0, :, MEASURE_NAMES.index("readings")] == 100).all()
    assert np.array_equal(evaluate(genome, drawn).measures, expected)
    # widened where it is held when a reading needed it: the next evaluation reads the full table
    assert drawn.complete == (noise > 0)
    again = make_trials(4, 8, (3, 9), noise)
    assert [t.measures for t in trace(genome, again)] == [t.measures for t in trace(genome, full)]

    class ReadsOften:
        def start(self, goal_direction):
            self.left = 100

        def act(self, observation):
            self.left -= 1
            return "SETCOURSEGOAL" if self.left == 99 else "MONITOR" if self.left > 0 else "STOP"

    assert ([t.measures for t in run_policy(ReadsOften(), make_trials(4, 8, (3, 9), noise), record=False)]
            == [t.measures for t in run_policy(ReadsOften(), full, record=False)])


def test_train_and_test_streams_differ():
    from monitorgp.sim import TEST_STREAM

    a = make_trials(5, 15, (2, 10), 0.2)
    b = make_trials(5, 15, (2, 10), 0.2, stream=TEST_STREAM)
    assert not np.array_equal(a.pairs.start_distance, b.pairs.start_distance)
    assert not np.array_equal(a.normals, b.normals)


def test_results_do_not_depend_on_batching_order_or_threads():
    batch = random_batch(np.random.default_rng(2), 120, 30)
    trials = make_trials(9, 15, (2, 10), 1.0)
    whole = evaluate(batch, trials, threads=2)
    single = evaluate(batch, trials, threads=1)
    assert np.array_equal(whole.measures, single.measures)
    order = np.random.default_rng(0).permutation(len(batch))
    shuffled = evaluate(
        type(batch)(batch.commands[order], batch.pointers[order], batch.lengths[order]), trials
    )
    assert np.array_equal(shuffled.measures, whole.measures[order])
    one = evaluate(batch.genome(17), trials)
    assert np.array_equal(one.measures[0], whole.measures[17])


def test_genomes_of_different_lengths_in_one_batch():
    from monitorgp import strategies

    genomes = [strategies.load(name) for name in strategies.names()]
    trials = make_trials(1, 10, (2, 10), 0.2)
    together = evaluate(genomes, trials)
    for i, g in enumerate(genomes):
        assert np.array_equal(evaluate(g, trials).measures[0], together.measures[i])


def test_invalid_conditions_are_refused():
    with pytest.raises(ValueError, match="lo > hi"):
        make_trials(0, 5, (10, 2), 0.2)
    with pytest.raises(ValueError, match="positive"):
        make_trials(0, 0, (2, 10), 0.2)
    with pytest.raises(ValueError, match="noise"):
        make_trials(0, 5, (2, 10), -0.1)
    with pytest.raises(ValueError, match="positive"):
        SimParams(step_length=0)


# ----------------------------------------------------------------------------- bounded memory


def test_trials_drawn_in_pieces_are_the_trials_drawn_at_once():
    whole = make_trials(3, 40, (2, 10), 0.5, stream=1)
    piece = make_trials(3, 15, (2, 10), 0.5, stream=1, first=25)
    assert np.array_equal(piece.normals, whole.normals[25:])
    for name in ("start_x", "start_y", "goal_x", "goal_y", "heading", "start_distance"):
        assert np.array_equal(getattr(piece.pairs, name), getattr(whole.pairs, name)[25:])


def test_trials_renoised_are_the_trials_drawn_with_that_noise_stream():
    fixed = make_trials(3, 40, (2, 10), 0.5, first=7)
    again = fixed.renoised(1_000_020)
    drawn = make_trials(3, 40, (2, 10), 0.5, noise_stream=1_000_020, first=7).widened()
    assert again.complete and again.source == drawn.source
    assert np.array_equal(again.normals, drawn.normals)
    assert not np.array_equal(again.normals[:, :64], fixed.normals[:, :64])
    for name in ("start_x", "start_y", "goal_x", "goal_y", "heading", "start_distance"):
        assert getattr(again.pairs, name) is getattr(fixed.pairs, name)
    with pytest.raises(ValueError, match="no noise stream"):
        Trials(fixed.pairs, 0.5, fixed.normals).renoised(1)


def test_tables_over_the_limit_are_refused_before_they_are_built(monkeypatch):
    from monitorgp.sim import evaluator, world

    with pytest.raises(ValueError, match="at most 134217 trials at a time"):
        make_trials(1, 10**8, (2, 10), 0.2)
    monkeypatch.setattr(evaluator, "MAX_TABLE_BYTES", 10_000)
    trials = make_trials(1, 20, (2, 10), 0.2)
    genomes = random_batch(np.random.default_rng(2), 50, 30)
    with pytest.raises(ValueError, match="over the limit"):
        evaluate(genomes, trials)
    with pytest.raises(ValueError, match="over the limit"):
        evaluator.trace(genomes.genome(0), trials)
    monkeypatch.undo()
    monkeypatch.setattr(world, "MAX_NOISE_TABLE_BYTES", 8 * 1000 * 10)
    with pytest.raises(ValueError, match="at most 10 trials"):
        make_trials(1, 11, (2, 10), 0.2)


def test_mean_fitness_in_blocks_is_the_evaluators_fitness():
    from monitorgp.sim import mean_fitness

    trials = make_trials(5, 17, (1, 4), 1.0)
    genomes = random_batch(np.random.default_rng(9), 301, 30)
    whole = evaluate(genomes, trials).fitness
    assert np.array_equal(mean_fitness(genomes, trials, block_bytes=17 * 13 * 8 * 7), whole)
    assert np.array_equal(mean_fitness(genomes, trials), whole)


# ----------------------------------------------------------------------------- the straight-run fast path


def _trace_measures(genome, trials, params=DEFAULT_PARAMS):
    from monitorgp.sim import MEASURE_NAMES, trace
    from monitorgp.sim.evaluator import END_REASONS

    codes = {name: code for code, name in END_REASONS.items()}
    return np.array([[codes[t.measures[n]] if n == "end_reason" else t.measures[n] for n in MEASURE_NAMES]
                     for t in trace(genome, trials, params)])


@pytest.mark.parametrize("seed", range(4))
def test_the_fast_path_agrees_with_the_command_by_command_path_on_random_genomes(seed):
    """evaluate() runs straight runs of MOVEs in one go; trace() runs every command one by one."""
    rng = np.random.default_rng(seed)
    genomes = random_batch(rng, 150, 30)
    params = SimParams(step_budget=[1000, 60, 250, 1000][seed])  # budgets that bind, too
    trials = make_trials(seed, 6, [(1, 4), (2, 10), (15, 18), (2, 10)][seed], [0.0, 0.2, 1.0, 5.0][seed], params)
    fast = evaluate(genomes, trials, params).measures
    for i in range(len(genomes)):
        assert np.array_equal(fast[i], _trace_measures(genomes.genome(i), trials, params)), i


@pytest.mark.parametrize("text", [
    # a long straight run into the obstacle, with the contact interrupt stopping it
    "MAIN:\n  SETCOURSEGOAL\n  ENABLE EVA 1\n  LOOP 10 TIMES\n  LOOP 10 TIMES\n  MOVE\nEVA 1 HANDLER:\n  IF EVA 1 <= 1.0 THEN STOP\n",
    # the reached flag's handler, and a budget that ends a run of MOVEs in its middle
    "MAIN:\n  SETCOURSEGOAL\n  ENABLE EVA 0\n  LOOP 10 TIMES\n  LOOP 7 TIMES\n  MOVE\nEVA 0 HANDLER:\n  TURNLEFT\n  MOVE\n",
    # runs of MOVEs inside a handler, with interrupts pending meanwhile
    "MAIN:\n  ENABLE EVA 3\n  ENABLE EVA 1\n  SETCOURSEGOAL\n  LOOP 3 TIMES\n  MONITOR EVA 3\nEVA 1 HANDLER:\n  TURNRIGHT\n"
    "EVA 3 HANDLER:\n  LOOP EVA 3 TIMES\n  LOOP 9 TIMES\n  MOVE\n",
    # proportional reduction with its loop bookkeeping
    "MAIN:\n  SETCOURSEGOAL\n  LOOP 10 TIMES\n  MONITOR EVA 3\n  IF EVA 3 <= 0.5 THEN STOP\n  LOOP EVA 3 TIMES\n  LOOP 4 TIMES\n  MOVE\n",
    # MOVEs written out one after another into the obstacle, the contact interrupt on
    "MAIN:\n  SETCOURSEGOAL\n  ENABLE EVA 1\n" + "  MOVE\n" * 24 + "  MONITOR EVA 3\nEVA 1 HANDLER:\n  TURNLEFT\n  MOVE\n  MOVE\n",
    # a blind approach written out, then proportional reduction by MOVEs written out (the PR
    # units taken by the first of them), the reached flag's interrupt on
    "MAIN:\n  SETCOURSEGOAL\n  ENABLE EVA 0\n" + "  MOVE\n" * 12 + "  LOOP 6 TIMES\n  MONITOR EVA 3\n"
    "  IF EVA 3 <= 0.3 THEN STOP\n  LOOP EVA 3 TIMES\n  MOVE\n  MOVE\n  MOVE\nEVA 0 HANDLER:\n  MOVE\n  MOVE\n",
    # MOVEs written out inside a handler while an interrupt is pending, and after a turn away
    "MAIN:\n  ENABLE EVA 3\n  ENABLE EVA 1\n  SETCOURSEGOAL\n  MONITOR EVA 3\n  TURNLEFT\n  MOVE\n  MOVE\n  MOVE\n"
    "EVA 3 HANDLER:\n  SETCOURSEGOAL\n  LOOP 4 TIMES\n  MOVE\n  MOVE\n  MOVE\n  MOVE\n  MONITOR EVA 3\n"
    "EVA 1 HANDLER:\n  MOVE\n  MOVE\n",
])
@pytest.mark.parametrize("budget", [1000, 37])
def test_the_fast_path_agrees_on_interrupts_contact_and_the_budget(text, budget):
    params = SimParams(step_budget=budget)
    genome = parse_program(text)
    for model in (params, SimParams(step_budget=budget, obstacle_size=1.0, goal_spread=0.0)):
        trials = make_trials(5, 12, (1, 12), 1.0, model)
        assert np.array_equal(evaluate(genome, trials, model).measures[0], _trace_measures(genome, trials, model))


# ----------------------------------------------------------------------------- repeated passes

# Loops whose passes repeat exactly: evaluate() skips the repeated passes (run_trial's
# repeated_passes), trace() runs every command. Each program is run on both models, with budgets
# that end it in the middle of a pass, and with costs whose sums are not exact (no skipping).
REPEATING = [
    # pure passes (switches and tests only) until the budget ends the trial
    "MAIN:\n  SETCOURSEGOAL\n  MONITOR EVA 3\n  LOOP 9 TIMES\n  LOOP 9 TIMES\n  NOP\n  ENABLE EVA 1\n"
    "  IF EVA 3 <= 0.5 THEN STOP\n  DISABLE EVA 0\n",
    # passes pressing on the obstacle, spending on MOVE and on MONITOR EVA 1
    "MAIN:\n  SETCOURSEGOAL\n  LOOP 9 TIMES\n  LOOP 9 TIMES\n  MOVE\n  NOP\n  MONITOR EVA 1\n",
    # quiet passes in the open, nested, ending at the obstacle's contact interrupt
    "MAIN:\n  SETCOURSEGOAL\n  MONITOR EVA 3\n  ENABLE EVA 1\n  LOOP 9 TIMES\n  LOOP 5 TIMES\n  NOP\n  MOVE\n"
    "  IF EVA 3 <= 0.5 THEN STOP\n  ENABLE EVA 0\nEVA 1 HANDLER:\n  TURNLEFT\n  MOVE\n",
    # proportional reduction by passes of several MOVEs and a NOP, then more passes in contact
    "MAIN:\n  SETCOURSEGOAL\n  MONITOR EVA 3\n  LOOP EVA 3 TIMES\n  LOOP 3 TIMES\n  MOVE\n  NOP\n  MOVE\n",
    # the heading set in the body (a change in the first pass only), inside a handler
    "MAIN:\n  TURNLEFT\n  ENABLE EVA 3\n  MONITOR EVA 3\nEVA 3 HANDLER:\n  LOOP 9 TIMES\n  LOOP 9 TIMES\n"
    "  MOVE\n  SETCOURSEGOAL\n  ENABLE EVA 0\n",
    # a straight run of MOVEs inside repeated passes, and the reached flag's handler
    "MAIN:\n  SETCOURSEGOAL\n  ENABLE EVA 0\n  LOOP 9 TIMES\n  LOOP 9 TIMES\n  NOP\n  LOOP 3 TIMES\n  MOVE\n"
    "EVA 0 HANDLER:\n  DISABLE EVA 0\n",
    # readings that draw no noise: pressing on the obstacle and reading 0 there, with the reading's
    # interrupt on (it fires once, then EVA 3 no longer changes)
    "MAIN:\n  SETCOURSEGOAL\n  ENABLE EVA 3\n  LOOP 10 TIMES\n  LOOP 10 TIMES\n  LOOP 10 TIMES\n  MOVE\n"
    "  MONITOR EVA 3\nEVA 3 HANDLER:\n  NOP\n",
    # walking away from the obstacle, reading the sensor's range (nothing ahead) at every pass
    "MAIN:\n  SETCOURSEGOAL\n  TURNLEFT\n  TURNLEFT\n  TURNLEFT\n  TURNLEFT\n  MONITOR EVA 3\n  LOOP 10 TIMES\n"
    "  LOOP 10 TIMES\n  MONITOR EVA 3\n  MOVE\n  MOVE\n",
    # walking diagonally past the obstacle while reading: its ray may see the obstacle before it
    # is passed, so only some passes repeat
    "MAIN:\n  SETCOURSEGOAL\n  TURNLEFT\n  LOOP 10 TIMES\n  LOOP 10 TIMES\n  MOVE\n  MONITOR EVA 3\n",
    # readings from a still robot, exact only where they draw no noise (w = 0 or contact)
    "MAIN:\n  SETCOURSEGOAL\n  LOOP 10 TIMES\n  LOOP 10 TIMES\n  MONITOR EVA 3\n  LOOP EVA 3 TIMES\n  NOP\n",
    # a pass that turns and turns back, still (pressing) or moving, with a handler that turns
    "MAIN:\n  SETCOURSEGOAL\n  ENABLE EVA 3\n  LOOP 10 TIMES\n  LOOP 10 TIMES\n  MOVE\n  TURNLEFT\n  MONITOR EVA 3\n"
    "  TURNRIGHT\n  SETCOURSEGOAL\nEVA 3 HANDLER:\n  TURNRIGHT\n  MOVE\n  TURNLEFT\n",
    # a turn that is a loop's whole body, its count from a reading, inside other loops
    "MAIN:\n  SETCOURSEGOAL\n  LOOP 5 TIMES\n  MONITOR EVA 3\n  LOOP EVA 3 TIMES\n  MOVE\n  LOOP EVA 3 TIMES\n"
    "  TURNLEFT\n",
    # a PR loop whose first pass uses the reading's units (compared from the first pass on)
    "MAIN:\n  SETCOURSEGOAL\n  LOOP 4 TIMES\n  MONITOR EVA 3\n  LOOP EVA 3 TIMES\n  NOP\n  MOVE\n  MOVE\n",
    # PR with no stop: once a reading is below one unit the robot stands still, reading on, and
    # near the obstacle a noisy reading is often clamped at 0 twice in a row (still noise drawn)
    "MAIN:\n  SETCOURSEGOAL\n  LOOP 10 TIMES\n  LOOP 10 TIMES\n  MONITOR EVA 3\n  LOOP EVA 3 TIMES\n  LOOP 4 TIMES\n"
    "  MOVE\n",
    # walking away inside a PR loop: each pass's reading leaves units the next pass's MOVE takes,
    # and the first pass began with none
    "MAIN:\n  SETCOURSEGOAL\n  TURNLEFT\n  TURNLEFT\n  TURNLEFT\n  TURNLEFT\n  MONITOR EVA 3\n  LOOP EVA 3 TIMES\n"
    "  MOVE\n  LOOP 10 TIMES\n  MOVE\n  MONITOR EVA 3\n",
]


@pytest.mark.parametrize("text", REPEATING)
@pytest.mark.parametrize("budget", [1000, 333, 37])
def test_repeated_passes_agree_with_the_command_by_command_path(text, budget):
    genome = parse_program(text)
    for model in (SimParams(step_budget=budget), SimParams(step_budget=budget, obstacle_size=1.0, goal_spread=0.0),
                  SimParams(step_budget=budget, move_cost=0.3, monitor_cost=0.7)):
        # the paper's ranges, and a range and noise outside them
        for distance, noise in (((1, 4), 0.2), ((2, 10), 0.2), ((15, 18), 0.2), ((6, 13), 2.0), ((0.5, 9), 0.0)):
            trials = make_trials(7, 8, distance, noise, model)
            assert np.array_equal(evaluate(genome, trials, model).measures[0], _trace_measures(genome, trials, model))


# Loop programs drawn at random from the commands the fast paths treat apart: readings, turns and
# SETCOURSEGOAL inside loops, handlers that turn and move, switches.
_LOOP_BODY = (["MOVE"] * 5 + ["MONITOR EVA 3"] * 3 + ["SETCOURSEGOAL"] * 2 + ["ENABLE EVA 3"] * 3
              + ["TURNLEFT", "TURNRIGHT", "NOP", "ENABLE EVA {e}", "DISABLE EVA {e}", "LOOP {k} TIMES"] * 2
              + ["IF EVA 3 <= {c} THEN STOP", "LOOP EVA 3 TIMES", "MONITOR EVA 1", "IF EVA 1 <= 0.0 THEN STOP"])
_HANDLER_BODY = (["MOVE"] * 3 + ["TURNLEFT", "TURNRIGHT", "TURNLEFT", "SETCOURSEGOAL", "MONITOR EVA 3", "NOP",
                                 "ENABLE EVA 3", "DISABLE EVA 3", "IF EVA 3 <= {c} THEN STOP", "LOOP {k} TIMES",
                                 "LOOP EVA 3 TIMES"])


def _loop_program(rng) -> str:
    def command(pool):
        return str(rng.choice(pool)).format(c=round(float(rng.uniform(0, 4)), 1), k=int(rng.integers(1, 11)),
                                            e=int(rng.choice([0, 1, 3])))

    lines = ["MAIN:"] + ["  " + command(["TURNLEFT", "TURNRIGHT", "SETCOURSEGOAL", "ENABLE EVA 3", "MOVE",
                                          "MONITOR EVA 3"]) for _ in range(rng.integers(0, 4))]
    for _ in range(rng.integers(1, 4)):
        lines.append(f"  LOOP {int(rng.integers(2, 11))} TIMES")
        lines += ["  " + command(_LOOP_BODY) for _ in range(rng.integers(1, 6))]
    for eva, chance in ((3, 0.8), (1, 0.3), (0, 0.3)):
        if rng.random() < chance:
            lines += [f"EVA {eva} HANDLER:"] + ["  " + command(_HANDLER_BODY) for _ in range(rng.integers(1, 5))]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("seed", range(6))
def test_the_fast_paths_agree_with_the_command_by_command_path_on_random_loop_programs(seed):
    """Programs that loop over readings, turns and handlers, on both models, noise-free and noisy,
    with budgets that bind: evaluate() multiplies out the passes that repeat, trace() runs every
    command. (Each case of an exact shortcut is met by some program here: a wrong one is found.)"""
    rng = np.random.default_rng(seed)
    texts = [_loop_program(rng) for _ in range(60)]
    genomes = [parse_program(text) for text in texts]
    big = seed % 2 == 0
    params = SimParams(step_budget=[1000, 333, 1000][seed % 3], obstacle_size=10.0 if big else 1.0,
                       goal_spread=0.5 if big else 0.0)
    noise = [0.0, 0.2, 0.0, 1.0, 0.0, 5.0][seed]
    trials = make_trials(seed, 5, [(1, 6), (0.3, 3), (4, 12), (2, 5), (9, 15), (1, 3)][seed], noise, params)
    fast = evaluate(genomes, trials, params).measures
    for i, genome in enumerate(genomes):
        assert np.array_equal(fast[i], _trace_measures(genome, trials, params)), texts[i]


@pytest.mark.parametrize("noise", [0.0, 0.5])
def test_a_reading_beyond_the_sensors_range_is_not_taken_for_nothing_ahead(noise):
    """Walking diagonally towards the face with a short-range sensor: the first readings are the
    range (the obstacle is ahead, but farther), later ones are not; the passes whose readings
    are the range must not be taken to repeat."""
    params = SimParams(sensor_range=2.5)
    genome = parse_program("MAIN:\n  SETCOURSEGOAL\n  TURNLEFT\n  LOOP 10 TIMES\n  LOOP 10 TIMES\n  MONITOR EVA 3\n"
                           "  IF EVA 3 <= 2.0 THEN STOP\n  MOVE\n")
    trials = make_trials(3, 12, (1.5, 2.4), noise, params)
    traced = _trace_measures(genome, trials, params)
    assert (traced[:, MEASURE_NAMES.index("end_reason")] == 1).all()  # each stopped when it read 2 or less
    assert np.array_equal(evaluate(genome, trials, params).measures[0], traced)


def test_repeated_passes_agree_on_an_evolved_population():
    """Evolved programs end in long loops (idle, pressing or walking); they must score the same
    whether their repeated passes are skipped or run command by command."""
    from monitorgp.evolve import GAParams, evolve
    from monitorgp.language import GenomeBatch
    from monitorgp.sim import Condition

    condition = Condition(0.2, (15.0, 18.0))
    result = evolve(condition, 3, GAParams(final_selection_pairs=0), max_new_generations=60)
    state = result.state
    batch = GenomeBatch.uniform(state.commands, state.pointers)
    trials = condition.trials(3, 6)
    fast = evaluate(batch, trials).measures
    from monitorgp.sim import MEASURE_NAMES

    assert (fast[:, :, MEASURE_NAMES.index("end_reason")] == 2).any()  # some end at the budget
    for i in range(0, len(batch), 8):
        assert np.array_equal(fast[i], _trace_measures(batch.genome(i), trials)), i


def test_energy_sums_are_exact_only_for_dyadic_costs():
    from monitorgp.sim import kernel

    assert kernel.energy_sums_exact(SimParams().kernel_vector(0.2))
    assert kernel.energy_sums_exact(SimParams(move_cost=0.25, monitor_cost=1e6).kernel_vector(0.2))
    assert not kernel.energy_sums_exact(SimParams(move_cost=0.1).kernel_vector(0.2))
    assert not kernel.energy_sums_exact(SimParams(monitor_cost=1e6, step_budget=10_000_000).kernel_vector(0.2))


def test_no_compiled_function_calls_a_compiled_function_of_another_module():
    """numba's cache notices a change only in the file of the function it compiled: a compiled
    caller of a compiled function in another file would go on running the callee's old code
    after an edit. So every compiled call stays within its module (sim/kernel.py is one file)."""
    import importlib
    import pkgutil

    import monitorgp

    try:
        from numba.core.registry import CPUDispatcher
    except ImportError:  # pragma: no cover
        pytest.skip("numba without CPUDispatcher")

    def names(code):
        found = set(code.co_names)
        for const in code.co_consts:
            if hasattr(const, "co_names"):
                found |= names(const)
        return found

    checked, crossing = 0, []
    for info in pkgutil.walk_packages(monitorgp.__path__, "monitorgp."):
        if info.name.endswith("__main__"):  # importing it runs the command line
            continue
        module = importlib.import_module(info.name)
        for value in vars(module).values():
            if not isinstance(value, CPUDispatcher) or value.py_func.__module__ != info.name:
                continue
            checked += 1
            for name in names(value.py_func.__code__):
                callee = value.py_func.__globals__.get(name)
                if isinstance(callee, CPUDispatcher) and callee.py_func.__module__ != info.name:
                    crossing.append(f"{info.name}.{value.__name__} calls {callee.py_func.__module__}.{name}")
    if checked == 0:
        pytest.skip("compiled with NUMBA_DISABLE_JIT=1: nothing is cached")
    assert crossing == []


def test_the_kernel_s_plain_constants_mirror_the_language():
    """numba folds plain ints into the compiled code, so the kernel keeps its own copies of the
    opcodes and EVA numbers: they must be the language's."""
    from monitorgp import language
    from monitorgp.sim import kernel

    for op in language.Op:
        assert getattr(kernel, op.name) == int(op), op.name
    for name in ("EVA_REACHED", "EVA_CONTACT", "EVA_GOAL_DIRECTION", "EVA_OBSTACLE_AHEAD"):
        assert getattr(kernel, name) == getattr(language, name), name
