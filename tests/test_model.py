"""The model's free values: goal placement and obstacle size, named models, and model selection.

Covers the goal's place on its face (geometry, readings, contact, determinism of the draws), the
named model presets (TOML, command line, stored definitions, old stores), the one agreement rule
with Table 1 on hand-made tables, and the model-selection command (resumable through the store).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from monitorgp import strategies
from monitorgp.config import to_dict
from monitorgp.experiment import SerialExecutor, Store, experiment_from_definition, parse_experiment
from monitorgp.language import parse_program
from monitorgp.sim import (
    DEFAULT_PARAMS,
    MODELS,
    SMALL_OBSTACLE,
    TEST_STREAM,
    Condition,
    SimParams,
    evaluate,
    fixed_trials,
    generate_pairs,
    make_trials,
    place_pairs,
    trace,
)
from monitorgp.studies import model_selection as ms
from monitorgp.studies import paper

SPREAD = SimParams(obstacle_size=4.0, goal_spread=0.8)


def command(*args):
    exe = os.path.join(os.path.dirname(sys.executable), "monitorgp")
    return [exe, *args] if os.path.exists(exe) else [sys.executable, "-m", "monitorgp", *args]


# ----------------------------------------------------------------------------- goal placement


@pytest.mark.parametrize("face", [0, 1, 2, 3])
@pytest.mark.parametrize("offset", [-1.0, -0.3, 0.0, 0.6, 1.0])
def test_the_goal_lies_on_its_face_and_the_start_on_the_goals_normal(face, offset):
    p = place_pairs([3.0], [face], params=SPREAD, offsets=[offset])
    half = SPREAD.obstacle_size / 2
    gx, gy = p.goal_x[0], p.goal_y[0]
    assert max(abs(gx), abs(gy)) == pytest.approx(half)  # on the boundary
    along = gy if face in (0, 2) else gx  # the coordinate along the face
    assert abs(along) == pytest.approx(abs(offset) * SPREAD.goal_spread * half)
    assert math.hypot(p.start_x[0] - gx, p.start_y[0] - gy) == pytest.approx(3.0)
    # The start lies on the outward normal through the goal: facing the goal sees the face at 3.
    (t,) = trace(parse_program("MAIN:\n  SETCOURSEGOAL\n  MONITOR EVA 3\n"), fixed_trials(p, params=SPREAD), SPREAD)
    assert t.monitoring_points[0]["value"] == pytest.approx(3.0)


def test_walking_the_whole_distance_to_an_offset_goal_touches_it_and_raises_reached():
    p = place_pairs([2.0], [1], params=SPREAD, offsets=[0.7])
    text = "MAIN:\n  SETCOURSEGOAL\n  ENABLE EVA 0\n  LOOP 10 TIMES\n  LOOP 2 TIMES\n  MOVE\nEVA 0 HANDLER:\n  IF EVA 0 <= 1.0 THEN STOP\n"
    (t,) = trace(parse_program(text), fixed_trials(p, params=SPREAD), SPREAD)
    assert t.measures["final_distance"] == pytest.approx(0.0, abs=1e-9)
    assert t.measures["hits"] == 1 and t.measures["end_reason"] == "stop"


def _along(pairs, faces):
    """The goal's offset from its face's middle, along the face's counter-clockwise tangent."""
    normal_x, normal_y = np.cos(np.asarray(faces) * np.pi / 2), np.sin(np.asarray(faces) * np.pi / 2)
    return -pairs.goal_x * normal_y + pairs.goal_y * normal_x


def test_looking_aside_sees_the_face_when_closer_than_the_goal_is_to_that_edge():
    """Facing the goal, TURNRIGHT looks towards the counter-clockwise edge, TURNLEFT towards the other."""
    half = SPREAD.obstacle_size / 2
    along = 0.5 * SPREAD.goal_spread * half  # offset 0.5 on face 0: 0.8 towards +y
    right, left = half - along, half + along  # distances from the goal to the two edges
    for turn, edge in (("TURNRIGHT", right), ("TURNLEFT", left)):
        program = parse_program(f"MAIN:\n  SETCOURSEGOAL\n  {turn}\n  MONITOR EVA 3\n")
        pairs = place_pairs([edge - 0.05, edge + 0.05], [0, 0], params=SPREAD, offsets=[0.5, 0.5])
        assert _along(pairs, [0, 0]) == pytest.approx([along, along])
        seen = [t.monitoring_points[0]["value"] < SPREAD.sensor_range
                for t in trace(program, fixed_trials(pairs, params=SPREAD), SPREAD)]
        assert seen == [True, False], turn


def test_goal_placement_keeps_each_pairs_distance_face_and_heading():
    plain = generate_pairs(5, 40, (2, 10), SMALL_OBSTACLE)
    spread = generate_pairs(5, 40, (2, 10), SPREAD)
    assert np.array_equal(plain.start_distance, spread.start_distance)
    assert np.array_equal(plain.heading, spread.heading) and np.array_equal(plain.goal_direction, spread.goal_direction)
    offsets = np.hypot(spread.goal_x, spread.goal_y) ** 2 - (SPREAD.obstacle_size / 2) ** 2
    assert np.all(offsets >= -1e-9) and np.ptp(offsets) > 0.5  # goals off the middle, and spread out
    again = generate_pairs(5, 40, (2, 10), SPREAD)
    assert np.array_equal(spread.goal_x, again.goal_x) and np.array_equal(spread.goal_y, again.goal_y)


def test_goal_spread_must_keep_the_goal_off_the_corners():
    with pytest.raises(ValueError, match="goal_spread"):
        SimParams(goal_spread=1.0)
    with pytest.raises(ValueError, match="goal_spread"):
        SimParams(goal_spread=-0.1)


def test_spread_is_left_out_of_definitions_at_its_neutral_value():
    assert "goal_spread" not in to_dict(SMALL_OBSTACLE)
    assert to_dict(SPREAD)["goal_spread"] == 0.8


# ----------------------------------------------------------------------------- default model geometry


def test_the_default_model_is_a_named_model_and_small_obstacle_is_todays():
    assert MODELS["default"] == DEFAULT_PARAMS == SimParams() == MODELS["selected"]
    assert (DEFAULT_PARAMS.obstacle_size, DEFAULT_PARAMS.goal_spread, DEFAULT_PARAMS.monitor_cost) == (10.0, 0.5, 20.0)
    assert MODELS["small-obstacle"] == SMALL_OBSTACLE
    assert SMALL_OBSTACLE.obstacle_size == 1.0 and SMALL_OBSTACLE.goal_spread == 0.0


def test_default_model_geometry_readings_contact_and_the_aside_view():
    p = DEFAULT_PARAMS
    half = p.obstacle_size / 2
    rng = np.random.default_rng(3)
    offsets = rng.uniform(-1, 1, 200)
    distances = rng.uniform(0.5, 18, 200)
    faces = rng.integers(0, 4, 200)
    pairs = place_pairs(distances, faces, params=p, offsets=offsets)
    trials = fixed_trials(pairs, params=p)
    straight = evaluate(parse_program("MAIN:\n  SETCOURSEGOAL\n  MONITOR EVA 3\n"), trials, p)
    reading = [t.monitoring_points[0]["value"] for t in trace(parse_program("MAIN:\n  SETCOURSEGOAL\n  MONITOR EVA 3\n"), trials, p)]
    assert np.allclose(reading, distances)  # straight ahead: exactly the distance (w = 0)
    assert np.all(straight.measure("hits")[0] == 0)
    # Looking 45° aside, the face is in view exactly when closer than the goal is to that edge.
    edge = half - _along(pairs, faces)  # TURNRIGHT looks towards the counter-clockwise edge
    assert np.all(np.abs(_along(pairs, faces)) <= p.goal_spread * half + 1e-9)
    aside = [t.monitoring_points[0]["value"] < p.sensor_range for t in
             trace(parse_program("MAIN:\n  SETCOURSEGOAL\n  TURNRIGHT\n  MONITOR EVA 3\n"), trials, p)]
    clear = np.abs(distances - edge) > 1e-6
    assert np.array_equal(np.array(aside)[clear], (distances < edge)[clear])
    # Walking straight in stops at contact on the face: one hit, at the goal.
    walk = evaluate(parse_program("MAIN:\n  SETCOURSEGOAL\n  LOOP 10 TIMES\n  LOOP 10 TIMES\n  LOOP 2 TIMES\n  MOVE\n"),
                    trials, p)
    assert np.all(walk.measure("hits")[0] == 1)
    assert np.allclose(walk.measure("final_distance")[0], 0.0, atol=1e-9)


# ----------------------------------------------------------------------------- named models


def test_an_experiment_file_names_its_model_and_sim_overrides_it():
    text = "[experiment]\nnoise = [0.2]\ndistances = ['2-10']\nmodel = 'small-obstacle'\n[sim]\nmonitor_cost = 5.0\n"
    e = parse_experiment(text, "x.toml", "x")
    assert e.sim == replace(SMALL_OBSTACLE, monitor_cost=5.0)
    assert experiment_from_definition(json.loads(json.dumps(e.definition()))).sim == e.sim
    default = parse_experiment("[experiment]\nnoise = [0.2]\ndistances = ['2-10']\n", "y.toml", "y")
    assert default.sim == DEFAULT_PARAMS
    assert experiment_from_definition(json.loads(json.dumps(default.definition()))).sim == DEFAULT_PARAMS
    overridden = parse_experiment(text, "x.toml", "x", model="default")
    assert overridden.sim == replace(DEFAULT_PARAMS, monitor_cost=5.0)


def test_an_unknown_model_is_a_one_line_error_naming_the_field():
    from monitorgp.config import ConfigError

    with pytest.raises(ConfigError, match=r"x.toml \[experiment\].model: expected one of"):
        parse_experiment("[experiment]\nnoise = [0.2]\ndistances = ['2-10']\nmodel = 'huge'\n", "x.toml", "x")


def test_a_definition_stored_before_goal_placement_existed_reads_back_as_the_small_obstacle():
    old_sim = to_dict(SMALL_OBSTACLE)  # what stores wrote: every field, no goal_spread
    assert "goal_spread" not in old_sim
    definition = {"name": "old", "noise": [0.2], "distances": [[2.0, 10.0]], "seeds": 1, "seed": 1,
                  "ga": {}, "sim": old_sim}
    assert experiment_from_definition(definition).sim == SMALL_OBSTACLE


def test_the_command_line_model_option_round_trips(tmp_path):
    small = subprocess.run(command("simulate", "pr", "--noise", "0.2", "--pairs", "5", "--json", "--model",
                                   "small-obstacle"), capture_output=True, text=True, timeout=300)
    assert small.returncode == 0, small.stderr
    expected = evaluate(strategies.load("pr"), make_trials(0, 5, (2, 10), 0.2, SMALL_OBSTACLE), SMALL_OBSTACLE).fitness[0]
    assert json.loads(small.stdout)["mean_fitness"] == pytest.approx(expected)
    db = tmp_path / "r.db"
    run = subprocess.run(command("evolve", "--noise", "0.2", "--distance", "2-4", "--population", "20",
                                 "--max-generations", "2", "--db", str(db), "--json", "--model", "small-obstacle"),
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["parameters"]["sim"] == to_dict(SMALL_OBSTACLE)
    with Store.open(db, readonly=True) as store:
        assert store.runs()[0].definition["sim"] == to_dict(SMALL_OBSTACLE)
    bad = subprocess.run(command("simulate", "pr", "--model", "huge"), capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--model" in bad.stderr


#: What stores wrote for the simulator before named models and goal placement existed.
OLD_SIM = {"step_length": 0.1, "obstacle_size": 1.0, "sensor_range": 50.0, "goal_radius": 0.05, "step_budget": 1000,
           "loop_eva_cap": 100, "move_cost": 0.5, "turn_cost": 0.5, "setcourse_cost": 0.5, "monitor_cost": 10.0,
           "base_reward": 1000.0, "closeness_reward": 500.0, "closeness_scale": 1.0, "hit_penalty": 1000.0,
           "language": {"loop_times_max": 10, "threshold_steps": 100, "threshold_unit": 0.1}}

SMALL_STUDY = """[experiment]
name = "old"
noise = [0.2]
distances = ["2-4"]
seeds = 2
seed = 5
test_pairs = 10
[ga]
population = 30
max_generations = 12
"""


def test_the_small_obstacle_model_writes_what_stores_wrote_before_it_had_a_name():
    assert to_dict(SMALL_OBSTACLE) == OLD_SIM


def test_a_store_of_the_small_obstacle_model_opens_resumes_and_reports(tmp_path):
    from monitorgp.experiment import load_experiment, run_experiment

    path = tmp_path / "old.toml"
    path.write_text(SMALL_STUDY)  # a file from before: no model named, so it meant the small obstacle
    old = load_experiment(path, model="small-obstacle")
    assert old.definition()["sim"] == OLD_SIM
    db = tmp_path / "old.db"

    class Stop(Exception):
        pass

    def stop_after_first(progress):
        if progress.done >= 1:
            raise Stop

    with Store.open(db) as store, pytest.raises(Stop):  # killed with one run finished, one started
        run_experiment(store, old, SerialExecutor(), checkpoint_every=4, on_progress=stop_after_first)
    status = subprocess.run(command("status", "--db", str(db)), capture_output=True, text=True, timeout=120)
    assert status.returncode == 0 and "1 of 2 runs finished" in status.stdout
    # The same file now means the default model: refused, with the way to resume it.
    refused = subprocess.run(command("experiment", str(path), "--db", str(db), "--quiet"), capture_output=True,
                             text=True, timeout=300)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1
    assert "sim.goal_spread" in refused.stderr or "sim.obstacle_size" in refused.stderr
    assert "--model small-obstacle" in refused.stderr
    resumed = subprocess.run(command("experiment", str(path), "--db", str(db), "--quiet", "--workers", "1",
                                     "--model", "small-obstacle"), capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    with Store.open(tmp_path / "straight.db") as store:
        run_experiment(store, old, SerialExecutor(), checkpoint_every=4)
        straight = {r.definition["seed"]: (r.best_genome, r.test_fitness) for r in store.runs()}
    with Store.open(db, readonly=True) as store:
        assert {r.definition["seed"]: (r.best_genome, r.test_fitness) for r in store.runs()} == straight
        assert all(r.definition["sim"] == OLD_SIM for r in store.runs())
    report = subprocess.run(command("report", "--db", str(db), "--out", str(tmp_path / "report")),
                            capture_output=True, text=True, timeout=600)
    assert report.returncode == 0, report.stderr


# ----------------------------------------------------------------------------- the agreement rule


def test_every_table_1_cell_has_a_class():
    classes = {key: paper.paper_class(*key) for key in paper.TABLE_1}
    assert classes[(3.0, (1.0, 4.0))] == paper.CHECK
    assert classes[(3.0, (2.0, 10.0))] == classes[(5.0, (2.0, 10.0))] == paper.NO_MONITORING
    assert sum(c == paper.PROPORTIONAL for c in classes.values()) == 12
    assert paper.paper_class(0.7, (1.0, 4.0)) is None and paper.agrees(paper.CHECK, 0.7, (1.0, 4.0)) is None
    assert paper.paper_attributes(1.0, (15.0, 18.0)) == {"passes beside", "monitors once"}


@pytest.mark.parametrize(("family", "expected"), [
    ("PR", paper.PROPORTIONAL), ("DPR", paper.PROPORTIONAL), ("PR²", paper.PROPORTIONAL),
    ("blind-then-PR", paper.PROPORTIONAL), ("beside-then-PR", paper.PROPORTIONAL), ("check", paper.CHECK),
    ("blind", paper.NO_MONITORING), ("pass-beside", paper.NO_MONITORING), ("nothing", paper.NO_MONITORING),
    ("periodic", paper.PERIODIC),
])
def test_baseline_families_fall_in_one_class(family, expected):
    assert paper.baseline_class(family) == expected


def test_every_tuned_family_has_a_class():
    from monitorgp.yardsticks.baselines import FAMILIES

    assert all(paper.baseline_class(f) in paper.CLASSES for f in FAMILIES)
    with pytest.raises(ValueError, match="unknown baseline family"):
        paper.baseline_class("spiral")


@pytest.mark.parametrize(("labels", "expected"), [
    (["monitors once", "PR"], paper.PROPORTIONAL), (["DPR", "passes beside"], paper.PROPORTIONAL),
    (["PR²"], paper.PROPORTIONAL), (["check", "passes beside"], paper.CHECK),
    (["no monitoring", "passes beside"], paper.NO_MONITORING), (["periodic"], paper.PERIODIC),
    (["monitors once"], None), ([], None),
])
def test_strategy_reader_labels_fall_in_one_class(labels, expected):
    assert paper.reader_class(labels) == expected


def test_monitors_once_is_four_fifths_of_trials_with_exactly_one_reading():
    assert paper.monitors_once([1] * 8 + [2, 0])
    assert not paper.monitors_once([1] * 7 + [2, 2, 0])
    assert not paper.monitors_once([])


def _family(name, train, test_trials, readings=1.0, once=1.0):
    return {"family": name, "train_fitness": train, "test_fitness": float(np.mean(test_trials)),
            "test_trials": list(test_trials), "readings": readings, "one_reading_share": once, "parameters": {},
            "program": "MAIN:\n  NOP\n", "candidates": 1, "hits": 0.0}


def test_judging_a_hand_made_cell_picks_the_training_winner_and_measures_its_lead_on_test():
    data = {"nothing": 1000.0, "families": [
        _family("check", 1300, [1250, 1260, 1240, 1250]),
        _family("DPR", 1310, [1200, 1220, 1210, 1210], readings=3.0, once=0.0),
        _family("PR", 1305, [1290, 1290, 1290, 1290]),  # same class as the winner: not the runner-up
        _family("blind", 1100, [1100] * 4, readings=0.0, once=0.0),
    ]}
    cell = ms.judge_cell(Condition(0.2, (1.0, 4.0)), data)
    assert cell.family == "DPR" and cell.strategy_class == paper.PROPORTIONAL and cell.agrees
    assert cell.runner_up == "check" and cell.lead == pytest.approx(-40.0)
    assert cell.lead_standard_error == pytest.approx(np.std([-50, -40, -30, -40], ddof=1) / 2)
    assert not cell.monitors_once
    check_cell = ms.judge_cell(Condition(3.0, (1.0, 4.0)), {"nothing": 1000.0, "families": [
        _family("check", 1300, [1300] * 4), _family("pass-beside", 1200, [1200] * 4, readings=0, once=0)]})
    assert check_cell.agrees and check_cell.attributes == {"monitors once": True, "passes beside": False}
    beside = ms.judge_cell(Condition(5.0, (2.0, 10.0)), {"nothing": 1000.0, "families": [
        _family("pass-beside", 1200, [1200] * 4, readings=0, once=0), _family("PR", 1100, [1100] * 4)]})
    assert beside.agrees and beside.passes_beside and beside.attributes == {"passes beside": True}
    assert not ms.judge_cell(Condition(5.0, (2.0, 10.0)), {"nothing": 1000.0, "families": [
        _family("blind-then-PR", 1201, [1200] * 4), _family("blind", 1200, [1200] * 4, 0, 0)]}).agrees


def test_the_most_agreement_wins_and_ties_go_to_the_model_closest_to_the_text():
    def result(changes, agreeing):
        cells = [ms.CellWinner(Condition(w, d), "PR", paper.PROPORTIONAL, 1.0, 1.0, runner_up=None, lead=None,
                               choice_lead=None, lead_standard_error=None, agrees=i < agreeing, monitors_once=False,
                               passes_beside=False)
                 for i, (w, d) in enumerate((w, d) for d in ms.PAPER_DISTANCES for w in ms.PAPER_NOISE)]
        return ms.CandidateResult(ms.Candidate(changes), cells)

    small = result((), 9)
    big = result((("obstacle_size", 5.0),), 11)
    big_spread = result((("obstacle_size", 5.0), ("goal_spread", 0.9)), 11)
    bigger = result((("obstacle_size", 10.0),), 11)
    assert big.agreement == 11 and big.judged == 15
    assert ms.choose([small, big_spread, bigger, big]) is big  # one change, and nearer 1 × 1 than 10 × 10
    assert ms.choose([small, result((), 12), big]).agreement == 12
    # Ranked by a mean over replicates when one is given.
    assert ms.choose([small, big], agreement=lambda r: 20 - r.agreement) is small


def test_candidates_parse_and_refuse_bad_fields():
    c = ms.Candidate.parse("obstacle_size=5, goal_spread=0.9")
    assert c.params == replace(SMALL_OBSTACLE, obstacle_size=5.0, goal_spread=0.9)
    assert c.name == "obstacle_size=5, goal_spread=0.9"
    with pytest.raises(ValueError, match="unknown field 'size'"):
        ms.Candidate.parse("size=5")
    with pytest.raises(ValueError, match="goal_spread"):
        ms.Candidate.parse("goal_spread=2")
    with pytest.raises(ValueError, match="expected FIELD=VALUE"):
        ms.Candidate.parse("obstacle_size")
    budget = ms.Candidate.parse("step_budget=500")
    assert budget.params.step_budget == 500 and isinstance(budget.params.step_budget, int)
    candidates = ms.default_candidates()
    assert len(candidates) == len(ms.OBSTACLE_SIZES) * len(ms.GOAL_SPREADS) + 2 * len(ms.MONITOR_COST_GEOMETRIES)
    assert len({c.params for c in candidates}) == len(candidates)
    assert ms.Candidate(()) in candidates and ms.Candidate(()).params == SMALL_OBSTACLE


# ----------------------------------------------------------------------------- model selection


def test_selection_tunes_each_cell_once_and_resumes_from_the_store(tmp_path):
    candidates = [ms.Candidate(()), ms.Candidate((("obstacle_size", 5.0), ("goal_spread", 0.9)))]
    grid = {"noise_levels": (3.0,), "distances": ((1.0, 4.0),)}
    with Store.open(tmp_path / "s.db") as store:
        first = ms.select(store, SerialExecutor(), candidates, seed=4, train_pairs=12, test_pairs=20, **grid)
        # One cell: the counts differ by at most one, so both are contenders and get a second replicate.
        assert first.computed == 4 and all(len(runs) == 2 for runs in first.replicates.values())
        assert first.cells == 4  # two candidates × one cell × two replicates, all tuned now
        assert first.replicates[candidates[0]][1].cells[0] != first.results[0].cells[0]  # other pairs
        again = ms.select(store, SerialExecutor(), candidates, seed=4, train_pairs=12, test_pairs=20, **grid)
        assert again.computed == 0 and again.cells == 4 and again.as_dict() == first.as_dict()
        more = ms.select(store, SerialExecutor(), candidates, seed=4, train_pairs=13, test_pairs=20, **grid,
                         replicates=1)
        assert more.computed == 2  # other pairs: a different definition
        race = ms.select(store, SerialExecutor(), candidates, seed=4, train_pairs=12, test_pairs=20, **grid,
                         replicates=3, race_margin=0)
        best = max(r.agreement for r in race.results)
        assert {c for c, runs in race.replicates.items() if len(runs) == 3} == {
            r.candidate for r in race.results if r.agreement == best}
    cell = first.results[0].cells[0]
    # The winner is the best family on the choosing pairs (each family tuned on the training
    # pairs), and its test figure is its mean on the test pairs.
    condition = Condition(3.0, (1.0, 4.0))
    train_seed, test_seed = ms.cell_seeds(4, condition)
    from monitorgp.yardsticks.baselines import CHOICE_STREAM, tune_all

    tuned = tune_all(condition.trials(train_seed, 12, SMALL_OBSTACLE),
                     condition.trials(test_seed, 20, SMALL_OBSTACLE, stream=TEST_STREAM), SMALL_OBSTACLE,
                     condition.distance, choosing=condition.trials(train_seed, 12, SMALL_OBSTACLE, stream=CHOICE_STREAM))
    best = max(tuned, key=lambda b: b.choice_fitness)
    assert cell.family == best.family and cell.test_fitness == pytest.approx(best.test_fitness)


def test_the_bayes_comparison_names_the_families_that_beat_the_policy_on_the_same_pairs(tmp_path):
    from monitorgp.yardsticks.bayes import run_bayes

    small = ms.Candidate(())  # on the small obstacle the noise-free check cue beats the 1-D optimum
    grid = {"noise_levels": (1.0,), "distances": ((1.0, 4.0),)}
    with Store.open(tmp_path / "s.db") as store:
        (c,) = ms.compare_with_bayes(store, SerialExecutor(), small, seed=3, train_pairs=30, test_pairs=60, **grid)
        assert store.optimum(ms.cell_definition(small, Condition(1.0, (1.0, 4.0)), 3, 30, 60)) is not None
    condition = Condition(1.0, (1.0, 4.0))
    _, test_seed = ms.cell_seeds(3, condition)
    test = condition.trials(test_seed, 60, SMALL_OBSTACLE, stream=TEST_STREAM)
    assert c.bayes == pytest.approx(run_bayes(test, (1.0, 4.0), SMALL_OBSTACLE).test_fitness, abs=1e-6)
    assert "check" in [family for family, _, _ in c.beaten_by]
    for _family, lead, se in c.beaten_by:
        assert lead > 2 * se
    assert c.best_one_dimensional[1] >= -2.0  # no one-dimensional family is clearly above the Bayes policy
    assert "| w=1, d=1-4 |" in ms.bayes_markdown(small, [c])


def test_the_model_select_command_writes_its_evidence(tmp_path):
    out = tmp_path / "out"
    args = ["model-select", "--candidate", "obstacle_size=3", "--pairs", "8", "--test-pairs", "10",
            "--db", str(tmp_path / "m.db"), "--out", str(out), "--workers", "1", "--no-bayes", "--replicates", "1"]
    done = subprocess.run(command(*args), capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr
    data = json.loads((out / "model_selection.json").read_text())
    assert data["chosen"] == "obstacle_size=3" and len(data["candidates"][0]["cells"]) == 15
    assert "| obstacle_size=3 |" in (out / "model_selection.md").read_text()
    again = subprocess.run(command(*args), capture_output=True, text=True, timeout=600)
    assert "0 cells tuned now, 15 read from" in again.stdout
    bad = subprocess.run(command("model-select", "--candidate", "wings=2"), capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--candidate" in bad.stderr
    bad = subprocess.run(command(*args[:-1], "0"), capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--replicates" in bad.stderr
