"""Each shipped reference strategy behaves as its name says."""

from __future__ import annotations

import math

import numpy as np
import pytest

from monitorgp import strategies
from monitorgp.sim import DEFAULT_PARAMS, SMALL_OBSTACLE, make_trials, trace

STEP = DEFAULT_PARAMS.step_length
SPREAD_MODEL = DEFAULT_PARAMS  # 10 × 10, the goal anywhere within 2.5 of its face's middle


def moves_after_each_reading(trial):
    """(reading, MOVEs executed before the next reading or the end) for each range reading."""
    out = []
    for event in trial.events:
        if event["op"] == "MONITOR" and event.get("eva") == 3:
            out.append([event["value"], 0])
        elif event["op"] == "MOVE" and out:
            out[-1][1] += 1
    return out


def traced(name, w=0.2, distance=(2, 10), count=40, seed=3, params=DEFAULT_PARAMS):
    return trace(strategies.load(name), make_trials(seed, count, distance, w, params), params)


def test_every_strategy_file_has_a_description():
    for name in strategies.names():
        assert strategies.description(name)
    assert {"pr", "dpr", "pr2", "periodic", "check", "monitor_once", "blind", "pass_beside"} <= set(strategies.names())


@pytest.mark.parametrize("w", [0.0, 0.2, 1.0])
def test_pr_moves_c_times_floor_of_each_reading_and_stops_within_one(w):
    for t in traced("pr", w=w):
        pairs = moves_after_each_reading(t)
        assert len(pairs) >= 1
        for reading, moves in pairs:
            if reading <= 1.0:
                assert moves == 0  # stopped
            elif t.measures["hits"] == 0:
                assert moves == 4 * math.floor(reading)  # c = 0.4: 4 MOVEs per unit
        if t.measures["end_reason"] == "stop":
            assert pairs[-1][0] <= 1.0


def test_dpr_adds_a_fixed_move_to_the_proportional_one():
    for t in traced("dpr"):
        for reading, moves in moves_after_each_reading(t):
            if reading > 1.0 and t.measures["hits"] == 0:
                assert moves == 2 + 3 * math.floor(reading)


def test_pr2_moves_in_proportion_to_the_squared_reading():
    for t in traced("pr2", distance=(1, 4)):
        for reading, moves in moves_after_each_reading(t):
            if reading > 1.0 and t.measures["hits"] == 0:
                assert moves == math.floor(reading) ** 2


def test_periodic_moves_a_fixed_distance_between_readings():
    for t in traced("periodic"):
        pairs = moves_after_each_reading(t)
        for reading, moves in pairs:
            if reading > 1.0 and t.measures["hits"] == 0:
                assert moves == 5
        assert len(pairs) >= 1


@pytest.mark.parametrize("w", [0.2, 5.0])
def test_check_looks_aside_and_stops_when_the_obstacle_is_seen(w):
    """On the small obstacle, with the goal in the middle of its face, the cue is exact and close."""
    for t in traced("check", w=w, params=SMALL_OBSTACLE):
        readings = t.monitoring_points
        assert all(p["heading"] == (t.goal_direction + 1) % 8 for p in readings)
        seen = [p for p in readings if p["value"] < DEFAULT_PARAMS.sensor_range]
        assert len(seen) <= 1 and t.measures["end_reason"] == "stop"
        # Seeing or not does not depend on the noise: never a hit, and it stops within 0.5.
        assert t.measures["hits"] == 0
        assert t.measures["final_distance"] <= 0.5 + 1e-9


@pytest.mark.parametrize("w", [0.2, 5.0])
def test_check_stops_at_first_sight_within_the_goals_distance_to_the_edge_it_looks_at(w):
    """With the goal off the middle of a 10 × 10 face (the default model), where the cue fires varies with it."""
    half = SPREAD_MODEL.obstacle_size / 2
    finals = []
    for t in traced("check", w=w, count=60, params=SPREAD_MODEL):
        readings = t.monitoring_points
        # It stops at the first reading ≤ 10 (a far face seen through heavy noise can read more).
        assert all(p["value"] > 10.0 for p in readings[:-1])
        goal, start = np.array(t.goal), np.array(t.start)
        normal = (start - goal) / t.start_distance
        tangent = np.array([-normal[1], normal[0]])
        to_edge = half + float(goal @ tangent)  # TURNLEFT looks towards −tangent: that edge
        if t.measures["hits"] == 0 and t.measures["end_reason"] == "stop":
            assert t.measures["final_distance"] <= to_edge + 1e-9
            finals.append(t.measures["final_distance"])
    assert len(finals) >= 40 and np.ptp(finals) > 1.0  # a spread of stopping points, not one


def test_monitor_once_reads_once_and_moves_in_proportion():
    for t in traced("monitor_once"):
        ((reading, moves),) = moves_after_each_reading(t)
        if t.measures["hits"] == 0:
            assert moves == 8 * math.floor(reading)


def test_blind_approach_never_reads_and_moves_a_fixed_distance():
    for t in traced("blind"):
        assert t.measures["monitors"] == 0
        if t.start_distance > 1.8:
            assert t.measures["final_distance"] == pytest.approx(t.start_distance - 1.8)
            assert t.measures["hits"] == 0


@pytest.mark.parametrize("w", [0.0, 5.0])
def test_pass_beside_never_hits_and_passes_at_the_side(w):
    """The shipped program steps clear of the small obstacle (a 5 × 5 one needs a step of 4.8)."""
    for t in traced("pass_beside", w=w, params=SMALL_OBSTACLE):
        assert t.measures["monitors"] == 0
        assert t.measures["hits"] == 0
        # The whole forward leg runs 0.6 to the side of the goal's normal.
        goal = np.array(t.goal)
        normal = (np.array(t.start) - goal) / t.start_distance
        offsets = [np.array([e["x"], e["y"]]) - goal for e in t.events if e["op"] == "MOVE"]
        side = [abs(normal[0] * v[1] - normal[1] * v[0]) for v in offsets]
        assert max(side[6:]) == pytest.approx(0.6, abs=1e-9)
        assert min(side[6:]) == pytest.approx(0.6, abs=1e-9)


def test_doing_nothing_scores_the_closeness_reward_at_the_start():
    for t in traced("nothing"):
        assert t.measures["fitness"] == pytest.approx(1000 + 500 * math.exp(-t.start_distance))
