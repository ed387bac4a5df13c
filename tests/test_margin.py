"""Shares of the margin: what the success criterion reads, and its standard error."""

from __future__ import annotations

import numpy as np
import pytest

from monitorgp.experiment import Store
from monitorgp.experiment.design import experiment_from_definition
from monitorgp.language import GenomeBatch, parse_program
from monitorgp.sim import CHOOSING_STREAM, JUDGING_STREAM, TEST_STREAM, evaluate, kernel
from monitorgp.studies.margin import (
    best_share_error,
    cell_margins,
    judged_shares,
    share_of_margin,
    share_standard_error,
    verdict,
)
from monitorgp.yardsticks import CellYardsticks


def test_standard_error_of_a_paired_share():
    evolved = np.array([10.0, 12.0, 14.0, 16.0])
    baseline = np.array([9.0, 12.0, 13.0, 18.0])  # differences 1, 0, 1, -2
    expected = np.std([1.0, 0.0, 1.0, -2.0], ddof=1) / 2 / 50
    assert share_standard_error(evolved, baseline, 50.0) == pytest.approx(expected)
    assert share_standard_error(evolved, evolved + 3.0, 50.0) == 0.0  # a constant shift is no uncertainty
    assert share_standard_error(evolved, baseline, 0.0) is None
    assert share_standard_error(evolved[:1], baseline[:1], 50.0) is None


def test_cell_margins_of_a_stored_study(atlas_store):
    db, _, source_id, _ = atlas_store
    with Store.open(db, readonly=True) as store:
        entry = next(e for e in store.experiments() if e["id"] == source_id)
        experiment = experiment_from_definition(entry["definition"])
        margins = cell_margins(store, source_id, experiment)
        yardsticks = {i: CellYardsticks.from_dict(d) for i, d in store.yardsticks(source_id).items()}
        runs = store.experiment_runs(source_id)
        assert len(margins) == len(experiment.cells())
        for cell, m in zip(experiment.cells(), margins, strict=True):
            y = yardsticks[cell.index]
            records = [r for i, _, r in runs if i == cell.index]
            best = max(records, key=lambda r: (r.best_fitness, -r.id))
            assert m.best_share == pytest.approx(share_of_margin(best.test_fitness, y))
            assert sorted(m.shares) == sorted(share_of_margin(r.test_fitness, y) for r in records)
            # The standard error, recomputed by hand from the two programs' per-pair fitness.
            trials = cell.condition.trials(experiment.test_seed(cell), experiment.ga.test_pairs, experiment.sim,
                                           stream=TEST_STREAM)
            both = GenomeBatch.from_genomes([parse_program(best.best_program), parse_program(y.best_baseline.program)])
            per_pair = evaluate(both, trials, experiment.sim).measures[..., kernel.M_FITNESS]
            assert per_pair[0].mean() == pytest.approx(best.test_fitness)  # the stored retest is this run
            margin = y.best_baseline.test_fitness - y.nothing
            if margin > 0:
                expected = np.std(per_pair[0] - per_pair[1], ddof=1) / np.sqrt(len(trials)) / margin
                assert m.best_share_se == pytest.approx(expected)
                assert best_share_error(store, best, y, experiment, cell) == pytest.approx(expected)
    counted = verdict(margins)
    assert counted["cells"] == len(margins)
    assert counted["best_run_reaches"] == sum(m.best_share >= 0.95 for m in margins)
    assert 0 <= counted["best_run_short_within_two_se"] <= len(margins) - counted["best_run_reaches"]


def test_shares_judged_on_many_fresh_pairs(atlas_store):
    db, _, source_id, _ = atlas_store
    with Store.open(db, readonly=True) as store:
        entry = next(e for e in store.experiments() if e["id"] == source_id)
        experiment = experiment_from_definition(entry["definition"])
        margins = cell_margins(store, source_id, experiment, judging_pairs=400)
        plain = cell_margins(store, source_id, experiment, judging_pairs=0)
        yardsticks = {i: CellYardsticks.from_dict(d) for i, d in store.yardsticks(source_id).items()}
        runs = store.experiment_runs(source_id)
    cells, checked = experiment.cells(), 0
    for cell, m in zip(cells, margins, strict=True):
        y = yardsticks[cell.index]
        records = [r for _, _, r in sorted((t for t in runs if t[0] == cell.index), key=lambda t: t[1])]
        # The yardsticks themselves judge to exactly 1 and 0.
        baseline, nothing = judged_shares([y.best_baseline.program, "MAIN:\n  NOP\n"], y, experiment, cell, 400)
        # By hand: the three programs on the judging pairs, which are not the test pairs.
        trials = cell.condition.trials(experiment.test_seed(cell), 400, experiment.sim, stream=JUDGING_STREAM)
        test = cell.condition.trials(experiment.test_seed(cell), 30, experiment.sim, stream=TEST_STREAM)
        assert not np.array_equal(trials.pairs.start_x[:30], test.pairs.start_x)
        fitness = evaluate(GenomeBatch.from_genomes([parse_program(r.best_program) for r in records]
                                                    + [parse_program(y.best_baseline.program), parse_program("MAIN:\n  NOP\n")]),
                           trials, experiment.sim).fitness
        if fitness[-2] > fitness[-1]:
            assert (baseline, nothing) == (pytest.approx(1.0), pytest.approx(0.0))
            assert m.judged_shares == pytest.approx(list((fitness[:-2] - fitness[-1]) / (fitness[-2] - fitness[-1])))
            checked += 1
        best = max(range(len(records)), key=lambda k: (records[k].picking_fitness, -records[k].id))
        assert m.judged_best_share == m.judged_shares[best]
        assert m.judged_median_share == pytest.approx(float(np.median(m.judged_shares)))
        assert m.row()["judged_best_share"] == round(m.judged_best_share, 3)
        # the judged values the report plots: the same means, each with its standard error
        values = m.judged_values
        assert [mean for mean, _ in values.runs] == pytest.approx(list(fitness[:-2]))
        assert (values.baseline[0], values.nothing[0]) == (pytest.approx(fitness[-2]), pytest.approx(fitness[-1]))
        assert values.picked == best and all(error > 0 for _, error in values.runs + [values.baseline])
        per_trial = evaluate(GenomeBatch.from_genomes([parse_program(records[best].best_program)]), trials,
                             experiment.sim).measure("fitness")[0]
        assert values.runs[best][1] == pytest.approx(np.std(per_trial, ddof=1) / np.sqrt(400))
    assert checked >= 1
    counted = verdict(margins)
    assert counted["judged_best_run_reaches"] == sum(m.judged_best_share >= 0.95 for m in margins)
    assert counted["judged_median_run_reaches"] == sum(m.judged_median_share >= 0.75 for m in margins)
    assert all(m.judged_shares is None and m.judged_values is None for m in plain)
    assert "judged_best_run_reaches" not in verdict(plain)
    assert "judged_best_share" not in plain[0].row()


def test_the_judged_criterion_of_a_stored_study_is_against_the_best_program_known_for_each_cell(atlas_store):
    from monitorgp import strategies
    from monitorgp.config import to_dict
    from monitorgp.experiment import pick_best_run
    from monitorgp.language import format_program
    from monitorgp.studies.judged import judge_cells, judged_verdict, judging_seed

    db, _, source_id, _ = atlas_store
    pairs = 400
    with Store.open(db, readonly=True) as store:
        entry = next(e for e in store.experiments() if e["id"] == source_id)
        experiment = experiment_from_definition(entry["definition"])
        judged = judge_cells(store, source_id, experiment, pairs=pairs)
        assert len(judged) == len(experiment.cells())
        sim = to_dict(experiment.sim)
        every_run = [r for r in store.runs() if r.finished]
        runs = store.experiment_runs(source_id)
        for cell, j in zip(experiment.cells(), judged, strict=True):
            c = cell.condition
            # Every candidate, by hand: each experiment's tuned baselines of the condition, every stored run.
            candidates = [b.program for e in store.experiments() if e["definition"]["sim"] == sim
                          for y in map(CellYardsticks.from_dict, store.yardsticks(e["id"]).values())
                          if (y.noise, tuple(y.distance)) == (c.noise, c.distance) for b in y.baselines]
            candidates += [r.best_program for r in every_run if r.definition["condition"]["noise"] == c.noise
                           and tuple(r.definition["condition"]["distance"]) == c.distance]
            records = [r for i, _, r in runs if i == cell.index]
            trials = c.trials(judging_seed(c), pairs, experiment.sim, stream=JUDGING_STREAM)
            genomes = [parse_program(p) for p in candidates + [r.best_program for r in records]]
            genomes.append(parse_program(format_program(strategies.load("nothing"))))
            fitness = evaluate(GenomeBatch.from_genomes(genomes), trials, experiment.sim).fitness
            # The best known: chosen on the choosing pairs, measured on the judging pairs.
            chosen = evaluate(GenomeBatch.from_genomes(genomes[: len(candidates)]),
                              c.trials(judging_seed(c), pairs, experiment.sim, stream=CHOOSING_STREAM),
                              experiment.sim).fitness
            best_known, nothing = fitness[int(np.argmax(chosen))], fitness[-1]
            assert j.best_known == pytest.approx(best_known) and j.nothing == pytest.approx(nothing)
            evolved = fitness[len(candidates) : -1]
            assert j.shares == pytest.approx(list((evolved - nothing) / (best_known - nothing)))
            assert records[j.picked] is not None and j.picked == records.index(pick_best_run(records))
            assert j.optimism == pytest.approx(records[j.picked].picking_fitness - evolved[j.picked])
            assert j.picked_share_se > 0 or j.margin <= 0
    counted = judged_verdict(judged)
    assert counted["cells"] == len(judged)
    assert counted["picked_run_reaches"] == sum(j.picked_share >= 0.95 for j in judged)
    assert counted["median_run_reaches"] == sum(j.median_share >= 0.85 for j in judged)
    optimism = [j.optimism for j in judged]
    assert counted["mean_optimism"] == pytest.approx(np.mean(optimism), abs=0.01)
