"""The judged criterion: a tiny stored study's runs against the best program known for
each cell, on fresh judging pairs; and the `monitorgp judge` command."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from monitorgp.config import to_dict
from monitorgp.experiment import Store, pick_best_run
from monitorgp.experiment.design import experiment_from_definition
from monitorgp.language import GenomeBatch, parse_program
from monitorgp.sim import CHOOSING_STREAM, JUDGING_STREAM, evaluate
from monitorgp.studies import judge_cells, judged_verdict, judging_seed
from monitorgp.yardsticks import CellYardsticks

PAIRS = 300


def _source(store, source_id):
    entry = next(e for e in store.experiments() if e["id"] == source_id)
    return experiment_from_definition(entry["definition"])


def test_each_cell_is_judged_against_the_best_program_known_for_it(atlas_store):
    db, _, source_id, _ = atlas_store
    with Store.open(db, readonly=True) as store:
        experiment = _source(store, source_id)
        cells = judge_cells(store, source_id, experiment, PAIRS)
        runs = store.finished_runs(source_id)
        every_run = [r for r in store.runs() if r.finished]
        # Tuned baselines of the same model only: an atlas's experiments at other monitoring costs are not.
        same_model = [e for e in store.experiments() if e["definition"].get("sim") == to_dict(experiment.sim)]
        assert len(same_model) < len(store.experiments())
        tuned = [CellYardsticks.from_dict(d) for e in same_model for d in store.yardsticks(e["id"]).values()]
    assert [c.condition for c in cells] == [cell.condition for cell in experiment.cells()]
    for cell, judged in zip(experiment.cells(), cells, strict=True):
        condition = cell.condition
        # By hand: the cell's own runs, every stored program of the condition and doing nothing, on
        # the judging pairs (seeded by the condition alone, so any setting is judged on the same).
        trials = condition.trials(judging_seed(condition), PAIRS, experiment.sim, stream=JUDGING_STREAM)
        assert judging_seed(condition) != experiment.test_seed(cell)
        records = runs[cell.index]
        known = [b.program for y in tuned if (y.noise, tuple(y.distance)) == (condition.noise, condition.distance)
                 for b in y.baselines] + [r.best_program for r in every_run
                                          if r.definition["condition"]["noise"] == condition.noise
                                          and tuple(r.definition["condition"]["distance"]) == condition.distance
                                          and r.definition["sim"] == to_dict(experiment.sim)]
        programs = [r.best_program for r in records] + known + ["MAIN:\n  NOP\n"]
        fitness = evaluate(GenomeBatch.from_genomes([parse_program(p) for p in programs]), trials,
                           experiment.sim).fitness
        own, candidates, nothing = fitness[: len(records)], fitness[len(records) : -1], fitness[-1]
        assert judged.nothing == pytest.approx(nothing)
        # The best known is chosen among every tuned baseline and every run of the condition on
        # pairs of its own (the same seed, another stream), and measured on the judging pairs.
        choosing = condition.trials(judging_seed(condition), PAIRS, experiment.sim, stream=CHOOSING_STREAM)
        assert not np.array_equal(choosing.pairs.start_x, trials.pairs.start_x)
        chosen = evaluate(GenomeBatch.from_genomes([parse_program(p) for p in known]), choosing,
                          experiment.sim).fitness
        best = int(np.argmax(chosen))
        assert judged.best_known == pytest.approx(candidates[best])
        assert judged.best_on_judging == pytest.approx(candidates.max())
        assert judged.best_on_judging >= judged.best_known
        assert judged.best_known_source.startswith(("tuned ", "run "))
        margin = candidates[best] - nothing
        assert margin > 0
        assert judged.shares == pytest.approx(list((own - nothing) / margin))
        assert all(e >= 0 for e in judged.share_errors)
        # The picked run is the one the cell picks, and its optimism is picking − judged fitness.
        picked = records.index(pick_best_run(records))
        assert judged.picked == picked and judged.picked_share == pytest.approx((own[picked] - nothing) / margin)
        assert judged.optimism == pytest.approx(judged.picking_fitness - own[picked])
        assert judged.median_share == pytest.approx(float(np.median((own - nothing) / margin)))
        assert judged.mean_trials == pytest.approx(np.mean([r.trials for r in records]))
        assert judged.mean_commands == pytest.approx(np.mean([r.commands for r in records]))
    verdict = judged_verdict(cells)
    assert verdict["cells"] == len(cells)
    assert verdict["picked_run_reaches"] == sum(c.picked_share >= 0.95 for c in cells)
    assert verdict["median_run_reaches"] == sum(c.median_share >= 0.85 for c in cells)
    assert verdict["picked_below_floor"] == sum(c.picked_share < 0.80 for c in cells)
    optimism = [c.optimism for c in cells]
    assert verdict["mean_optimism"] == pytest.approx(np.mean(optimism), abs=0.005)
    assert verdict["optimism_within_two_se"] == (abs(np.mean(optimism))
                                                 <= 2 * np.std(optimism, ddof=1) / np.sqrt(len(optimism)))
    assert verdict["mean_bar_flattery"] == pytest.approx(np.mean([c.best_on_judging - c.best_known for c in cells]),
                                                         abs=0.005)


def _judge(*args):
    return subprocess.run([sys.executable, "-m", "monitorgp", "judge", *args], capture_output=True, text=True,
                          timeout=300)


def test_the_judge_command_prints_the_cells_and_the_verdict(atlas_store, tmp_path):
    db, _, source_id, _ = atlas_store
    before = db.read_bytes()
    done = _judge("--db", str(db), "--experiment", "tiny-source", "--pairs", str(PAIRS), "--json")
    assert done.returncode == 0, done.stderr
    printed = json.loads(done.stdout)
    with Store.open(db, readonly=True) as store:
        cells = judge_cells(store, source_id, _source(store, source_id), PAIRS)
    assert printed["cells"] == [c.row() for c in cells] and printed["verdict"] == judged_verdict(cells)
    text = _judge("--db", str(db), "--experiment", "tiny-source", "--pairs", str(PAIRS))
    assert text.returncode == 0, text.stderr
    assert "picked run >= 95%" in text.stdout and "w=0, d=1-4" in text.stdout
    assert "commands/run" in text.stdout and " commands executed (the model's count" in text.stdout
    assert f"best known chosen on {PAIRS} other pairs" in text.stdout
    assert db.read_bytes() == before  # judging writes nothing
    import inspect

    from monitorgp.cli.judge import judge
    from monitorgp.studies import JUDGING_PAIRS

    assert inspect.signature(judge).parameters["pairs"].default.default == JUDGING_PAIRS
    for args, expected in ((["--db", str(tmp_path / "none.db")], "none.db"),
                           (["--db", str(db), "--pairs", "0"], "'--pairs': expected a positive integer"),
                           (["--db", str(db), "--experiment", "nope"], "no experiment named 'nope'")):
        bad = _judge(*args)
        assert bad.returncode == 2, args
        assert bad.stderr.count("\n") == 1 and expected in bad.stderr and "Traceback" not in bad.stderr
    assert not (tmp_path / "none.db").exists()


def test_the_best_known_is_chosen_apart_from_the_pairs_that_measure_it(atlas_store):
    # On few pairs the luckiest program on the judging pairs is often not the one the choosing
    # pairs pick: the bar is then the chosen program's judged fitness, below the luckiest one's.
    db, _, source_id, _ = atlas_store
    pairs = 13
    with Store.open(db, readonly=True) as store:
        experiment = _source(store, source_id)
        cells = judge_cells(store, source_id, experiment, pairs)
        every_run = [r for r in store.runs() if r.finished]
        tuned = [CellYardsticks.from_dict(d) for e in store.experiments()
                 if e["definition"].get("sim") == to_dict(experiment.sim) for d in store.yardsticks(e["id"]).values()]
    flattered = 0
    for cell, judged in zip(experiment.cells(), cells, strict=True):
        c = cell.condition
        known = [b.program for y in tuned if (y.noise, tuple(y.distance)) == (c.noise, c.distance)
                 for b in y.baselines] + [r.best_program for r in every_run if r.definition["condition"]["noise"] == c.noise
                                          and tuple(r.definition["condition"]["distance"]) == c.distance
                                          and r.definition["sim"] == to_dict(experiment.sim)]
        batch = GenomeBatch.from_genomes([parse_program(p) for p in known])
        on = {stream: evaluate(batch, c.trials(judging_seed(c), pairs, experiment.sim, stream=stream),
                               experiment.sim).fitness for stream in (JUDGING_STREAM, CHOOSING_STREAM)}
        assert judged.best_known == pytest.approx(on[JUDGING_STREAM][int(np.argmax(on[CHOOSING_STREAM]))])
        assert judged.best_on_judging == pytest.approx(on[JUDGING_STREAM].max())
        flattered += judged.best_on_judging > judged.best_known + 1e-9
    assert flattered >= 1
    assert judged_verdict(cells)["mean_bar_flattery"] > 0
