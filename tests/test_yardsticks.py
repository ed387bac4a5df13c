"""Yardsticks: baselines, the clairvoyant bound, the Bayes policy and its bounds, the commands."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from monitorgp import strategies
from monitorgp.evolve import CALIBRATED
from monitorgp.language import GenomeBatch, parse_program, random_batch
from monitorgp.reading.strategy import read_strategy
from monitorgp.sim import (
    DEFAULT_PARAMS,
    SMALL_OBSTACLE,
    TEST_STREAM,
    Condition,
    SimParams,
    evaluate,
    fixed_trials,
    make_trials,
    place_pairs,
    trace,
)
from monitorgp.sim.policy import run_policy
from monitorgp.yardsticks import BayesPolicy, clairvoyant_bound, trial_bounds, tune_all
from monitorgp.yardsticks.baselines import (
    FAMILIES,
    ONE_DIMENSIONAL_FAMILIES,
    beside_then_pr,
    blind,
    check,
    check_then_pr,
    family_grid,
    looped_blind_then_pr,
    moves,
    pass_beside,
    periodic,
    proportional,
    squared,
    tune,
)
from monitorgp.yardsticks.bayes import bounds, run_bayes
from monitorgp.yardsticks.clairvoyant import clairvoyant_on_line

CONDITIONS = [Condition(0.2, (2, 10)), Condition(1.0, (1, 4)), Condition(0.0, (2, 10)), Condition(3.0, (15, 18))]


# ----------------------------------------------------------------------------- baselines


@pytest.mark.parametrize("n", [0, 1, 7, 10, 11, 13, 37, 64, 97, 100, 101, 150, 199, 360])
def test_move_blocks_make_exactly_n_moves(n):
    text = "MAIN:\n" + "".join(f"  {line}\n" for line in ["SETCOURSEGOAL", *moves(n)])
    (t,) = trace(parse_program(text), fixed_trials(place_pairs([45.0])))
    assert t.measures["moves"] == n


@pytest.mark.parametrize(
    ("candidate", "family", "constants"),
    [
        (proportional(4, 10, 10), "PR", {"c": 0.4}),
        (proportional(3, 10, 10, fixed=2), "DPR", {"c": 0.3, "b": 0.2}),
        (periodic(5, 10, 25), "periodic", {"distance": 0.5}),
        (proportional(5, 4, 10, blind=15), "PR", {"c": 0.5}),
        (proportional(3, None, 6, blind=24), "PR", {"c": 0.3}),
        (blind(18), "no monitoring", {}),
        (check(5, 20, 10), "check", {}),
    ],
)
def test_baseline_programs_are_read_as_their_family(candidate, family, constants):
    reading = read_strategy(parse_program(candidate.text), make_trials(3, 40, (2, 10), 0.2, stream=TEST_STREAM))
    assert family in reading.families
    label = reading.label(family)
    for key, value in constants.items():
        assert label.constants[key] == pytest.approx(value, abs=0.011)


LARGE = SimParams(obstacle_size=5.0, goal_spread=0.9)


@pytest.mark.parametrize(
    ("candidate", "sim", "families"),
    [
        (squared(10, 10), SMALL_OBSTACLE, ["PR²"]),
        (beside_then_pr(6, 8, 2), SMALL_OBSTACLE, ["monitors once", "DPR", "passes beside"]),
        (pass_beside(6, 60), SMALL_OBSTACLE, ["no monitoring", "passes beside"]),
        (check_then_pr(5, 30, 5, 10), LARGE, ["PR"]),
        (check_then_pr(5, 30, 5, 10, both_sides=True), LARGE, ["PR"]),
        (check(4, 30, after=10, both_sides=True), LARGE, ["check"]),
        (looped_blind_then_pr(20, 4, None, 5), DEFAULT_PARAMS, ["PR"]),
    ],
    ids=lambda v: v.family if hasattr(v, "family") else None,
)
def test_the_new_families_are_read_as_their_class(candidate, sim, families):
    """What the strategy reader sees agrees with the class the agreement rule gives the family."""
    from monitorgp.studies import paper

    reading = read_strategy(parse_program(candidate.text), make_trials(3, 40, (2, 10), 0.2, sim, stream=TEST_STREAM), sim)
    assert reading.families == families
    assert paper.reader_class(reading.families) == paper.baseline_class(candidate.family)


def test_check_with_dead_reckoning_moves_a_fixed_distance_after_first_sight():
    """On sight the EVA 3 handler faces the goal and moves ``after``; the main program then stops."""
    candidate = check(5, 20, after=15)
    half = LARGE.obstacle_size / 2
    pairs = place_pairs([4.0, 6.3], [0, 2], params=LARGE)  # goals in the middle: sight within 2.5
    for t in trace(parse_program(candidate.text), fixed_trials(pairs, 3.0, params=LARGE), LARGE):
        seen_at = [e for e in t.events if e["op"] == "MONITOR" and e["value"] < 10][0]
        remaining = math.hypot(seen_at["x"] - t.goal[0], seen_at["y"] - t.goal[1])
        assert half - 0.5 < remaining < half + 1e-9  # seen within one move s = 0.5 of the edge distance
        assert t.measures["final_distance"] == pytest.approx(remaining - 1.5)
        assert t.measures["end_reason"] == "stop" and t.measures["hits"] == 0


def test_every_family_has_a_grid_and_tuning_takes_the_best_on_training():
    train = make_trials(1, 60, (2, 10), 1.0)
    test = make_trials(0, 30, (2, 10), 1.0, stream=TEST_STREAM)
    for family in FAMILIES:
        grid = family_grid(family, (2, 10))
        assert len(grid) > 10
        tuned = tune(family, train, test, distance=(2, 10))
        scores = [evaluate(parse_program(c.text), train).fitness[0] for c in grid[:: max(1, len(grid) // 60)]]
        assert tuned.train_fitness >= max(scores) - 1e-9
        assert tuned.test_fitness == pytest.approx(evaluate(parse_program(tuned.program), test).fitness[0])


@pytest.mark.parametrize("blind_steps", [5, 37, 150])
def test_a_looped_blind_approach_runs_in_the_handler_after_the_first_reading(blind_steps):
    """Any length of approach takes a few commands: the handler's loops end its segment."""
    candidate = looped_blind_then_pr(blind_steps, 3, None, 5)
    assert len(parse_program(candidate.text).commands) <= 16
    (t,) = trace(parse_program(candidate.text), fixed_trials(place_pairs([20.0])))
    kinds = [e["op"] for e in t.events]
    first, second = [i for i, op in enumerate(kinds) if op == "MONITOR"][:2]
    assert kinds[first:second].count("MOVE") == blind_steps  # the whole approach, before the second reading
    assert all(e["op"] != "MOVE" for e in t.events[:first])


def test_a_reduction_without_a_threshold_has_no_stop_and_no_t():
    candidate = proportional(3, None, 6, blind=24)
    assert "IF" not in candidate.text and "t" not in candidate.parameters
    assert len(parse_program(candidate.text).commands) == 30  # the IF's place holds a 24th blind MOVE
    assert "IF EVA 3 <= 0.4 THEN STOP" in proportional(3, 4, 6, blind=20).text


def test_where_a_long_blind_approach_pays_the_tuned_blind_then_pr_fits_it_without_a_threshold():
    """At moderate noise and short range the best 30-command blind-then-PR walks almost to the
    nearest start and never stops on a reading: one with a threshold has to walk three or four
    steps less, and its early stops cost more than they save."""
    condition = Condition(1.3, (3, 8))
    train, test = condition.trials(5, 300), condition.trials(6, 2000, stream=TEST_STREAM)
    tuned = tune("blind-then-PR", train, test, distance=condition.distance, max_commands=30)
    assert "t" not in tuned.parameters and "IF" not in tuned.program and tuned.parameters["m"] >= 2.2
    thresholded = [c for c in family_grid("blind-then-PR", condition.distance) if "t" in c.parameters
                   and len(parse_program(c.text).commands) <= 30]
    fitness = evaluate(GenomeBatch.from_genomes([parse_program(c.text) for c in thresholded]), train).fitness
    rival = thresholded[int(np.argmax(fitness))]
    per_trial = evaluate(GenomeBatch.from_genomes([parse_program(tuned.program), parse_program(rival.text)]),
                         test).measure("fitness")
    difference = per_trial[0] - per_trial[1]
    assert difference.mean() > 2 * difference.std(ddof=1) / math.sqrt(len(difference)), (rival.parameters,
                                                                                         difference.mean())


# ----------------------------------------------------------------------------- the clairvoyant bound


def test_clairvoyant_bound_by_hand():
    # 3.37 from the goal: 34 steps reach it (closeness → 500, never attained), 17 energy.
    assert clairvoyant_bound(3.37) == pytest.approx(1000 + 500 - 0.5 * 34)
    # on the line, facing the goal: 33 steps leave 0.07
    assert clairvoyant_on_line(3.37, facing=True) == pytest.approx(1000 + 500 * math.exp(-0.07) - 16.5)
    assert clairvoyant_on_line(3.37, facing=False) == pytest.approx(1000 + 500 * math.exp(-0.07) - 17.0)


@pytest.mark.parametrize("condition", CONDITIONS, ids=lambda c: c.label())
def test_no_program_or_policy_beats_the_clairvoyant_bound(condition):
    trials = condition.trials(4, 120, stream=TEST_STREAM)
    bound = trial_bounds(trials)
    genomes = [strategies.load(n) for n in strategies.names()]
    for g in genomes:
        assert (evaluate(g, trials).measure("fitness")[0] <= bound + 1e-9).all()
    batch = random_batch(np.random.default_rng(3), 400, 30)
    assert (evaluate(batch, trials).measure("fitness") <= bound[None, :] + 1e-9).all()
    for b in tune_all(condition.trials(1, 60), trials, distance=condition.distance):
        assert (evaluate(parse_program(b.program), trials).measure("fitness")[0] <= bound + 1e-9).all()
    bayes = np.array(run_bayes(trials, condition.distance).trial_fitness)
    assert (bayes <= bound + 1e-9).all()


# ----------------------------------------------------------------------------- the Bayes policy


def test_noise_free_bayes_policy_reads_once_and_walks_to_the_last_step():
    trials = make_trials(8, 40, (2, 10), 0.0, stream=TEST_STREAM)
    for t in run_policy(BayesPolicy(0.0, (2, 10)), trials):
        d = t.start_distance
        n = math.ceil(d / 0.1 - 1e-9) - 1  # the last step that does not touch
        assert [e["op"] for e in t.events] == ["SETCOURSEGOAL", "MONITOR"] + ["MOVE"] * n
        assert t.measures["final_distance"] == pytest.approx(d - 0.1 * n, abs=1e-9)
        cost = DEFAULT_PARAMS.monitor_cost
        assert t.measures["fitness"] == pytest.approx(1000 + 500 * math.exp(-(d - 0.1 * n)) - 0.5 - cost - 0.5 * n)


def test_a_known_distance_needs_no_reading():
    # The prior is one distance: the policy knows it and walks without looking.
    (t,) = run_policy(BayesPolicy(1.0, (3.37, 3.37)), make_trials(1, 1, (3.37, 3.37), 1.0))
    assert t.measures["readings"] == 0
    assert t.measures["fitness"] == pytest.approx(1000 + 500 * math.exp(-0.07) - 0.5 - 0.5 * 33)


@pytest.mark.parametrize("condition", [Condition(0.2, (2, 10)), Condition(1.0, (1, 4)), Condition(5.0, (2, 10))],
                         ids=lambda c: c.label())
def test_bayes_policy_is_at_least_as_good_as_every_one_dimensional_baseline(condition):
    test = condition.trials(11, 300, stream=TEST_STREAM)
    bayes = np.array(run_bayes(test, condition.distance).trial_fitness)
    for b in tune_all(condition.trials(12, 150), test, distance=condition.distance):
        if b.family not in ONE_DIMENSIONAL_FAMILIES:
            continue
        baseline = evaluate(parse_program(b.program), test).measure("fitness")[0]
        difference = bayes - baseline
        standard_error = difference.std(ddof=1) / math.sqrt(len(difference))
        assert difference.mean() + 2 * standard_error >= 0, (b.family, difference.mean(), standard_error)


def test_check_looks_aside_for_a_noise_free_cue_and_beats_the_one_dimensional_optimum_at_short_range():
    """On the small obstacle (goal in the middle of its face) seen / not seen at 45° does not depend
    on w: a check scores the same at every noise level and beats the Bayes policy of the 1-D task."""
    program = parse_program(check(5, 8, 10).text)
    small = SMALL_OBSTACLE
    scores = [evaluate(program, Condition(w, (1, 4)).trials(11, 300, small, stream=TEST_STREAM), small).fitness[0]
              for w in (0.2, 1.0, 5.0)]
    assert max(scores) - min(scores) < 1e-9
    test = Condition(1.0, (1, 4)).trials(11, 300, small, stream=TEST_STREAM)
    difference = (evaluate(program, test, small).measure("fitness")[0]
                  - np.array(run_bayes(test, (1, 4), small).trial_fitness))
    assert difference.mean() - 3 * difference.std(ddof=1) / math.sqrt(len(difference)) > 0


def test_in_the_default_model_the_aside_cue_is_coarse_and_the_bayes_policy_beats_check():
    """With the goal off the middle of a 10 × 10 face the same check loses to the 1-D Bayes policy."""
    program = parse_program(check(5, 8, 10).text)
    test = Condition(1.0, (1, 4)).trials(11, 300, stream=TEST_STREAM)
    difference = evaluate(program, test).measure("fitness")[0] - np.array(run_bayes(test, (1, 4)).trial_fitness)
    assert difference.mean() + 3 * difference.std(ddof=1) / math.sqrt(len(difference)) < 0


@pytest.mark.parametrize("condition", [Condition(0.0, (2, 10)), Condition(0.2, (2, 10)), Condition(1.0, (15, 18))],
                         ids=lambda c: c.label())
def test_the_optimum_lies_between_the_bounds(condition):
    b = bounds(condition.distance, condition.trials(2, 150, stream=2))
    assert b.upper_bound >= b.policy_value - 3 * b.policy_standard_error
    if condition.noise == 0:  # the relaxation is the problem itself: only the grid and simulation are left
        assert b.gap <= b.discretisation + 3 * b.policy_standard_error


# ----------------------------------------------------------------------------- commands


def command(*args):
    exe = os.path.join(os.path.dirname(sys.executable), "monitorgp")
    return [exe, *args] if os.path.exists(exe) else [sys.executable, "-m", "monitorgp", *args]


def test_baselines_command():
    done = subprocess.run(command("baselines", "--noise", "0.2", "--distance", "2-10", "--pairs", "40", "--json"),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    data = json.loads(done.stdout)
    families = [f["family"] for f in data["families"]]
    assert families == [f for f in FAMILIES if f in families] and len(families) >= 8
    for f in data["families"]:
        assert f["program"].startswith("MAIN:") and f["train_fitness"] > 0
    assert data["nothing"] < data["clairvoyant_bound"]
    # By default only what the default GA's genome can express competes, as in the yardsticks.
    assert data["max_commands"] == CALIBRATED.genome_length
    language = DEFAULT_PARAMS.language
    for f in data["families"]:
        assert len(parse_program(f["program"], "baseline", language).commands) <= CALIBRATED.genome_length
    human = subprocess.run(command("baselines", "--noise", "1", "--distance", "1-4", "--pairs", "30"),
                           capture_output=True, text=True, timeout=300)
    assert human.returncode == 0 and "blind-then-PR" in human.stdout and "clairvoyant bound" in human.stdout
    assert f"at most {CALIBRATED.genome_length} commands" in human.stdout.splitlines()[0]
    # Lifted, longer programs compete: at long range a blind approach needs more than 30 MOVEs.
    lifted = subprocess.run(command("baselines", "--noise", "0.2", "--distance", "15-18", "--pairs", "20", "--json",
                                    "--any-length"), capture_output=True, text=True, timeout=300)
    assert lifted.returncode == 0, lifted.stderr
    lifted = json.loads(lifted.stdout)
    assert lifted["max_commands"] is None
    assert [f["family"] for f in lifted["families"]] == list(FAMILIES)  # every family has a program
    assert max(len(parse_program(f["program"], "baseline", language).commands)
               for f in lifted["families"]) > CALIBRATED.genome_length
    bad = subprocess.run(command("baselines", "--distance", "4-1"), capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1


def test_yardsticks_command_stores_and_the_report_shows_them(tmp_path):
    (tmp_path / "small.toml").write_text(
        "[experiment]\nname = 'small'\nnoise = [0.2, 1.0]\ndistances = ['2-10']\nseeds = 2\ntest_pairs = 20\n"
        "[ga]\npopulation = 40\nmax_generations = 10\n")
    db = tmp_path / "r.db"
    assert subprocess.run(command("experiment", str(tmp_path / "small.toml"), "--db", str(db), "--quiet",
                                  "--workers", "1"), capture_output=True, timeout=600).returncode == 0
    done = subprocess.run(command("yardsticks", "--db", str(db), "--workers", "2"), capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("Bayes") == 2
    again = subprocess.run(command("yardsticks", "--db", str(db)), capture_output=True, text=True, timeout=600)
    assert again.stdout == done.stdout and again.stderr == ""  # stored: nothing recomputed
    report = subprocess.run(command("report", "--db", str(db), "--out", str(tmp_path / "out")),
                            capture_output=True, text=True, timeout=600)
    assert report.returncode == 0, report.stderr
    page = (tmp_path / "out" / "report.html").read_text()
    assert "<h2>Yardsticks</h2>" in page and "evolved share" in page
    assert (tmp_path / "out" / "yardsticks.png").stat().st_size > 5000


def test_yardsticks_are_computed_once_per_condition_and_model_and_shared(tmp_path):
    from monitorgp.experiment import SerialExecutor, Store, parse_experiment
    from monitorgp.experiment.design import Cell
    from monitorgp.yardsticks import CellYardsticks, study

    class Counting(SerialExecutor):
        submitted = 0

        def submit(self, fn, *args):
            Counting.submitted += 1
            return super().submit(fn, *args)

    text = "[experiment]\nname = '{name}'\nnoise = [1.0]\ndistances = ['1-4']\nseeds = {seeds}\ntest_pairs = 20\n" \
           "[ga]\npopulation = {population}\n"
    first = parse_experiment(text.format(name="a", seeds=2, population=40), "a.toml", "a")
    second = parse_experiment(text.format(name="b", seeds=3, population=60), "b.toml", "b")
    cell = Cell(0, Condition(1.0, (1.0, 4.0)))
    assert study.yardstick_definition(first, cell) == study.yardstick_definition(second, cell)
    other_model = parse_experiment(text.format(name="c", seeds=2, population=40) + "[sim]\nmonitor_cost = 5.0\n",
                                   "c.toml", "c")
    assert study.yardstick_definition(other_model, cell) != study.yardstick_definition(first, cell)
    with Store.open(tmp_path / "r.db") as store:
        ids = [store.register_experiment(e.definition(), "", []) for e in (first, second)]
        done = study.compute(store, ids[0], first, Counting())
        assert Counting.submitted == 1
        again = study.compute(store, ids[1], second, Counting())
        assert Counting.submitted == 1  # taken from the cache
        assert again[0].as_dict() == done[0].as_dict()
        assert store.yardsticks(ids[1])[0] == done[0].as_dict()
        # Yardsticks tuned on an earlier version of the grids are read as they are until a new
        # computation replaces them.
        older = {**done[0].as_dict(), "nothing": -1.0}
        older.pop("baselines_version")
        with store.transaction() as conn:
            conn.execute("DELETE FROM optima")
        store.save_yardsticks(ids[1], 0, older)
        assert CellYardsticks.from_dict(store.yardsticks(ids[1])[0]).baselines_version is None
        assert study.pending(store, ids[1], second) is True
        assert store.yardsticks(ids[1])[0]["nothing"] == -1.0  # kept until replaced
        renewed = study.compute(store, ids[1], second, Counting())
        assert Counting.submitted == 2 and renewed[0].baselines_version == done[0].baselines_version
        timeless = lambda data: {k: v for k, v in data.items() if k != "seconds"}  # noqa: E731
        assert timeless(store.yardsticks(ids[1])[0]) == timeless(done[0].as_dict())


def test_yardsticks_beside_the_runs_change_no_run_and_equal_those_computed_after(tmp_path):
    """reproduce computes the yardsticks on the runs' workers while the grid runs."""
    import sqlite3

    from monitorgp.experiment import (
        ProcessExecutor,
        SerialExecutor,
        Store,
        parse_experiment,
        run_experiment,
    )
    from monitorgp.yardsticks import study

    design = parse_experiment("[experiment]\nname = 'side'\nnoise = [1.0]\ndistances = ['1-4', '2-10']\nseeds = 2\n"
                              "test_pairs = 20\n[ga]\npopulation = 40\nmax_generations = 8\n", "side.toml", "side")

    def runs(db):
        with sqlite3.connect(db) as conn:
            return conn.execute("SELECT key, best_genome, best_fitness, test_fitness, generations, evaluations"
                                " FROM runs ORDER BY key").fetchall()

    executor = ProcessExecutor(2)
    try:
        with Store.open(tmp_path / "beside.db") as store:
            beside = run_experiment(store, design, executor, side_tasks=study.side_tasks(store, design))
            assert not study.pending(store, beside, design)
            together = store.yardsticks(beside)
    finally:
        executor.close()
    with Store.open(tmp_path / "after.db") as store:
        after = run_experiment(store, design, SerialExecutor())
        assert study.pending(store, after, design)
        separately = {i: y.as_dict() for i, y in study.compute(store, after, design, SerialExecutor()).items()}
    assert runs(tmp_path / "beside.db") == runs(tmp_path / "after.db")
    assert sorted(together) == [0, 1]
    for cell in together:
        assert {k: v for k, v in together[cell].items() if k != "seconds"} == \
               {k: v for k, v in separately[cell].items() if k != "seconds"}


def test_yardsticks_tune_only_programs_a_genome_can_express():
    from monitorgp.experiment import load_preset
    from monitorgp.yardsticks.study import yardstick_definition

    condition = Condition(1.0, (15.0, 18.0))
    train, test = condition.trials(3, 20), condition.trials(4, 10, stream=TEST_STREAM)
    free = tune("blind-then-PR", train, test, distance=condition.distance)
    limited = tune("blind-then-PR", train, test, distance=condition.distance, max_commands=30)
    assert len(parse_program(free.program).commands) > 30  # the best of every length needs a long approach
    assert len(parse_program(limited.program).commands) <= 30
    assert limited.candidates < free.candidates and limited.train_fitness <= free.train_fitness
    assert tune("beside-then-PR", train, test, distance=condition.distance, max_commands=30) is None  # none fits
    experiment = load_preset("quick")
    definition = yardstick_definition(experiment, experiment.cells()[0])
    assert definition["max_commands"] == experiment.ga.genome_length == 30
