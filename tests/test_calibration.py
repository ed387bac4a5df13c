"""The calibration judge (docs/calibration.md): thresholds, run verdicts and the leak test."""

from __future__ import annotations

import numpy as np
import pytest

from monitorgp import strategies
from monitorgp.experiment import SerialExecutor, Store, parse_experiment, run_experiment
from monitorgp.language import parse_program
from monitorgp.sim import TEST_STREAM, Condition, evaluate, make_trials, trace
from monitorgp.studies.calibration import blind_share_within, judge, verdict_rows
from monitorgp.yardsticks import concat
from monitorgp.yardsticks.baselines import tune

SMALL = """
[experiment]
name = "small"
noise = [0.2]
distances = ["2-10"]
seeds = 3
seed = 7
test_pairs = 20

[ga]
population = 60
max_generations = 12
final_selection_pairs = 40
"""


def test_blind_share_within_by_hand():
    trials = make_trials(0, 4, (2, 10), 0.2)
    trials.pairs.start_distance[:] = [2.0, 2.05, 3.0, 5.0]
    # 16–20 MOVEs bring the first two within 0.5 (20 leaves 0.0 for the first: contact, not close), 26–30 the
    # third; no length serves two of the last three.
    assert blind_share_within(trials, 0.5, 0.1) == pytest.approx(0.5)
    trials.pairs.start_distance[:] = [2.0, 2.05, 2.3, 5.0]
    assert blind_share_within(trials, 0.5, 0.1) == pytest.approx(0.75)  # 19 MOVEs leave 0.1, 0.15, 0.4


@pytest.fixture(scope="module")
def judged(tmp_path_factory):
    db = tmp_path_factory.mktemp("calibration") / "small.db"
    experiment = parse_experiment(SMALL, "small.toml", "small")
    with Store.open(db) as store:
        experiment_id = run_experiment(store, experiment, SerialExecutor())
        verdicts = judge(store, experiment_id, experiment)
        runs = [record for _, _, record in store.experiment_runs(experiment_id)]
    return experiment, verdicts, runs


def test_threshold_is_the_tuned_pr_baseline_less_two_percent_of_its_margin(judged):
    experiment, verdicts, _ = judged
    (cell,) = verdicts
    condition = Condition(0.2, (2.0, 10.0))
    test = condition.trials(experiment.test_seed(experiment.cells()[0]), 20, experiment.sim, stream=TEST_STREAM)
    train = concat([condition.trials(experiment.run_seed(experiment.cells()[0], r), experiment.ga.training_pairs,
                                     experiment.sim) for r in range(3)])
    pr = tune("PR", train, test, experiment.sim, (2.0, 10.0))
    nothing = evaluate(strategies.load("nothing"), test).fitness[0]
    assert cell.pr_baseline == pytest.approx(pr.test_fitness)
    assert cell.nothing == pytest.approx(nothing)
    assert cell.threshold == pytest.approx(pr.test_fitness - 0.02 * (pr.test_fitness - nothing))
    assert cell.check_baseline == pytest.approx(tune("check", train, test, experiment.sim, (2.0, 10.0)).test_fitness)


def test_run_verdicts_follow_the_retest_traces(judged):
    experiment, verdicts, runs = judged
    (cell,) = verdicts
    assert len(cell.runs) == 3
    test = cell.condition.trials(experiment.test_seed(experiment.cells()[0]), 20, experiment.sim, stream=TEST_STREAM)
    by_id = {r.id: r for r in runs}
    for verdict in cell.runs:
        record = by_id[verdict.run_id]
        counts = np.array([t.measures["readings"] for t in trace(parse_program(record.best_program), test)])
        assert verdict.readings == pytest.approx(counts.mean())
        assert verdict.several_readings == (np.mean(counts > 1) >= 0.5)
        assert verdict.reads_once == (np.mean(counts == 1) >= 0.5)
        assert verdict.good_enough == (record.test_fitness >= cell.threshold)
        assert verdict.success == (verdict.several_readings and verdict.pr_like and verdict.good_enough)
        assert not verdict.leak
    assert cell.best.train_fitness == max(r.train_fitness for r in cell.runs)
    (row,) = verdict_rows(verdicts)
    assert row["seeds"] == 3 and row["seeds_succeeding"] == cell.successes and row["leaks"] == 0
    assert row["cell_success"] == cell.best.success
