"""The strategy atlas: computed resumably into a store, read back as maps, rules and a
transfer matrix."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from monitorgp.atlas import FULL, QUICK, run_atlas
from monitorgp.atlas.design import design_from_experiments, is_atlas_experiment, narrow_ranges
from monitorgp.experiment import Store, make_executor, run_experiment
from monitorgp.report.atlas import write_atlas
from monitorgp.sim import TEST_STREAM, SimParams
from monitorgp.studies import paper
from monitorgp.studies.atlas import (
    PhasePoint,
    find_rules,
    read_atlas,
    stored_design,
    summary_lines,
)
from monitorgp.studies.margin import share_of_margin
from monitorgp.studies.summary import select_experiment
from monitorgp.yardsticks import CHOICE_STREAM, CellYardsticks, cell_yardsticks
from monitorgp.yardsticks import study as yardstick_study
from tiny_atlas import SOURCE, source_experiment


def test_the_full_atlas_has_its_design_s_grid():
    assert len(FULL.noise_levels) >= 11 and FULL.noise_levels[0] == 0.0 and FULL.noise_levels[-1] == 5.0
    assert len(FULL.distance_ranges) >= 10 and FULL.distance_ranges[0][0] == 1.0 and FULL.distance_ranges[-1][1] == 20.0
    assert {2.0, 10.0, 20.0} <= set(FULL.monitor_costs)
    assert len(FULL.evolution_noise) >= 5 and len(FULL.evolution_distances) >= 5 and FULL.evolution_seeds >= 3
    assert FULL.sim.monitor_cost == 20.0  # the evolution subgrid runs at the model's (paper's) cost
    from monitorgp.evolve import DEFAULT_GA
    from monitorgp.experiment import load_preset

    assert FULL.ga == DEFAULT_GA == load_preset("paper").ga  # and evolves with the study's GA
    # Adjacent, equally wide, covering the span.
    ranges = narrow_ranges(1.0, 20.0, 10)
    assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:], strict=False))
    assert np.allclose([hi - lo for lo, hi in ranges], 1.9)
    with pytest.raises(ValueError, match="monitoring cost"):
        replace(QUICK, monitor_costs=(2.0,))
    with pytest.raises(ValueError, match="evolution_noise"):
        replace(QUICK, evolution_noise=(9,))


def test_every_point_is_computed_and_counted(atlas_store):
    db, design, _, seen = atlas_store
    with Store.open(db, readonly=True) as store:
        reading = read_atlas(store, design)
    assert len(reading.phase) == design.points() == 8
    assert reading.missing == []
    # One unit per distinct yardstick (the evolution cell is a phase cell: computed once), one
    # run, and the transfer task.
    assert seen[-1] == (8 + 1 + 1, 8 + 1 + 1)
    assert [done for done, _ in seen] == sorted(done for done, _ in seen)


def test_the_family_map_against_hand_checked_points(atlas_store):
    db, design, _, _ = atlas_store
    with Store.open(db, readonly=True) as store:
        reading = read_atlas(store, design)
    by_key = {(p.cost, p.noise, p.distance): p for p in reading.phase}
    # Exact readings near the goal, and cheap: a reading-driven (proportional) family wins.
    assert paper.baseline_class(by_key[(2.0, 0.0, (1.0, 4.0))].family) == paper.PROPORTIONAL
    assert paper.baseline_class(by_key[(20.0, 0.0, (1.0, 4.0))].family) == paper.PROPORTIONAL
    # Far and very noisy at the full cost: readings are not worth their price, a blind approach wins.
    assert by_key[(20.0, 3.0, (4.0, 9.0))].family == "blind"
    # And each point is what the yardsticks give when computed directly, outside the atlas.
    phase = design.phase(20.0)
    cell = phase.cells()[3]
    definition = yardstick_study.yardstick_definition(phase, cell, design.train_pairs, design.simulated_pairs)
    condition = cell.condition
    sim = SimParams(**{**design.sim.__dict__, "monitor_cost": 20.0})
    direct = cell_yardsticks(condition, condition.trials(definition["train_seed"], design.train_pairs, sim),
                             condition.trials(definition["test_seed"], design.ga.test_pairs, sim, stream=TEST_STREAM),
                             sim, condition.trials(definition["test_seed"], design.simulated_pairs, sim,
                                                   stream=yardstick_study.SIMULATION_STREAM),
                             threads=1, max_commands=design.ga.genome_length,
                             choosing=condition.trials(definition["train_seed"], design.train_pairs, sim,
                                                       stream=CHOICE_STREAM))
    point = by_key[(20.0, condition.noise, condition.distance)]
    assert point.family == direct.best_baseline.family
    assert point.bayes == pytest.approx(direct.bayes)
    ranked = sorted(direct.baselines, key=lambda b: -b.choice_fitness)
    runner_up = next(b for b in ranked if b.family != ranked[0].family)
    assert point.lead == pytest.approx(ranked[0].choice_fitness - runner_up.choice_fitness)


def test_transfer_matrix_diagonals(atlas_store):
    db, design, source_id, _ = atlas_store
    with Store.open(db, readonly=True) as store:
        reading = read_atlas(store, design)
        yardsticks = {i: CellYardsticks.from_dict(d) for i, d in store.yardsticks(source_id).items()}
        runs = store.experiment_runs(source_id)
    t = reading.transfer
    assert t is not None and t.evolved.shape == t.tuned.shape == (2, 2)
    # A cell's best tuned program on its own test pairs *is* the margin's top: share 1.
    assert np.allclose(np.diag(t.tuned), 1.0)
    # A cell's evolved winner on its own pairs: the retest the store already holds.
    for index in (0, 1):
        best = max((r for i, _, r in runs if i == index), key=lambda r: (r.best_fitness, -r.id))
        assert t.evolved[index, index] == pytest.approx(share_of_margin(best.test_fitness, yardsticks[index]))
    assert "evolved winners" in t.sentence() and "best tuned programs" in t.sentence()


def test_atlas_experiments_are_not_the_study(atlas_store):
    db, design, source_id, _ = atlas_store
    with Store.open(db, readonly=True) as store:
        assert select_experiment(store, None)[0] == source_id
        assert stored_design(store).evolution() == design.evolution()
        names = [e["name"] for e in store.experiments()]
    assert sum(is_atlas_experiment(n) for n in names) == 3 and not is_atlas_experiment(SOURCE)
    assert design_from_experiments("atlas", []) is None


def test_files_are_written(atlas_store, tmp_path):
    db, design, _, _ = atlas_store
    with Store.open(db, readonly=True) as store:
        made = write_atlas(read_atlas(store, design), tmp_path / "out")
    for key in ("atlas_phase", "atlas_evolution", "atlas_transfer", "phase_table", "evolution_table",
                "transfer_table", "markdown"):
        assert made[key].exists() and made[key].stat().st_size > 0
    table = (tmp_path / "out" / "atlas_phase.csv").read_text().splitlines()
    assert table[0].startswith("monitor_cost,noise,distance_lo,distance_hi,family,class,runner_up,lead")
    assert len(table) == 1 + 8


def point(cost, w, lo, family):
    return PhasePoint(cost, w, (lo, lo + 2), family, "x", 1.0, 0.0, 0.0, 0.0)


def test_rules_recover_a_known_region():
    # DPR wherever w ≤ 1 and the cost is at most 10; blind elsewhere.
    points = [point(c, w, lo, "DPR" if w <= 1 and c <= 10 else "blind")
              for c in (2.0, 10.0, 20.0) for w in (0.0, 0.5, 1.0, 2.0, 3.0) for lo in (1.0, 3.0, 5.0)]
    rules = {r.family: r for r in find_rules(points)}
    dpr = rules["DPR"]
    assert dpr.correct == dpr.total == 45 and dpr.covered == dpr.positives == 18
    assert sorted(dpr.conditions) == [("cost", "≤", 10.0), ("noise", "≤", 1.0)]
    assert dpr.text.startswith("DPR is best when ") and "right at 45 of 45 points" in dpr.text
    # Distance bounds are stated by the ranges' edges.
    far = [point(20.0, w, lo, "blind" if lo >= 5 else "PR") for w in (0.0, 2.0) for lo in (1.0, 3.0, 5.0, 7.0)]
    rules = {r.family: r for r in find_rules(far)}
    assert rules["blind"].conditions == [("distance", "≥", 5.0)]
    assert rules["PR"].conditions == [("distance", "≤", 5.0)]


def test_no_rule_for_an_anecdote():
    points = [point(20.0, w, lo, "DPR") for w in (0.0, 1.0, 2.0) for lo in (1.0, 3.0, 5.0, 7.0)]
    points[0] = point(20.0, 0.0, 1.0, "check")  # a single point: no region is drawn round it
    assert [r.family for r in find_rules(points)] == []  # DPR everywhere else: "always", nothing to separate


KILLED = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    from tiny_atlas import SOURCE, source_experiment, tiny_design
    from monitorgp.atlas import run_atlas
    from monitorgp.experiment import Store, make_executor
    with Store.open(sys.argv[1]) as store:
        run_atlas(store, tiny_design({source!r}), make_executor(1), checkpoint_every=2)
""")


def test_a_killed_atlas_resumes_to_the_same_table(atlas_store, tmp_path):
    db, design, _, _ = atlas_store
    copy = tmp_path / "k.db"
    # The source experiment first (so the transfer is part of the atlas here too).
    with Store.open(db, readonly=True) as store, Store.open(copy) as target:
        source = source_experiment(design)
        run_experiment(target, source, make_executor(1), side_tasks=yardstick_study.side_tasks(target, source))
    script = tmp_path / "killed.py"
    script.write_text(KILLED.format(tests=str(Path(__file__).parent), source=SOURCE))
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    process = subprocess.Popen([sys.executable, str(script), str(copy)], env=env, start_new_session=True)
    try:
        deadline = time.time() + 240
        while time.time() < deadline and process.poll() is None:
            with Store.open(copy, readonly=True) as store:
                done = sum(len(store.yardsticks(e["id"])) for e in store.experiments() if is_atlas_experiment(e["name"]))
            if done >= 3:
                break
            time.sleep(0.2)
        assert process.poll() is None, "the atlas finished before it could be killed"
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(30)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    with Store.open(copy, readonly=True) as store:
        partial = read_atlas(store, design)
    assert partial.missing and 3 <= len(partial.phase) < 8
    done = subprocess.run([sys.executable, str(script), str(copy)], env=env, timeout=600)
    assert done.returncode == 0
    with Store.open(copy, readonly=True) as store:
        resumed = read_atlas(store, design)
    with Store.open(db, readonly=True) as store:
        straight = read_atlas(store, design)
    assert resumed.missing == []
    assert sorted(resumed.phase_rows(), key=str) == sorted(straight.phase_rows(), key=str)
    assert [p.row() for p in resumed.evolved] == [p.row() for p in straight.evolved]
    assert np.array_equal(resumed.transfer.evolved, straight.transfer.evolved)
    assert summary_lines(resumed) == summary_lines(straight)


def test_the_command_refuses_bad_input_in_one_line(tmp_path):
    bad = tmp_path / "bad.db"
    bad.write_text("not a database")
    for argv, expected in (
        (["atlas", "--db", str(bad), "--out", str(tmp_path / "o")], "not a monitorgp results database"),
        (["atlas", "--workers", "0", "--db", str(tmp_path / "new.db")], "'--workers' / '-j': expected a positive integer"),
        (["atlas", "--checkpoint-every", "0", "--db", str(tmp_path / "new.db")], "--checkpoint-every"),
        (["atlas", "--db", str(tmp_path / "new.db"), "--out", str(bad)], "'--out'"),
    ):
        done = subprocess.run([sys.executable, "-m", "monitorgp", *argv], capture_output=True, text=True, timeout=120)
        assert done.returncode == 2, argv
        assert done.stderr.count("\n") == 1 and expected in done.stderr and "Traceback" not in done.stderr
    assert bad.read_text() == "not a database"  # nothing written over it
    assert not (tmp_path / "new.db").exists() and not (tmp_path / "o").exists()


def test_on_a_dask_cluster_the_atlas_is_the_same(atlas_store, tmp_path):
    from monitorgp.experiment import DaskExecutor

    db, design, _, _ = atlas_store
    copy = tmp_path / "d.db"
    executor = DaskExecutor("local", 2)
    try:
        with Store.open(copy) as store:
            source = source_experiment(design)
            run_experiment(store, source, executor, side_tasks=yardstick_study.side_tasks(store, source))
            run_atlas(store, design, executor)
            on_dask = read_atlas(store, design)
    finally:
        executor.close()
    with Store.open(db, readonly=True) as store:
        serial = read_atlas(store, design)
    assert sorted(on_dask.phase_rows(), key=str) == sorted(serial.phase_rows(), key=str)
    assert [p.row() for p in on_dask.evolved] == [p.row() for p in serial.evolved]
    assert np.array_equal(on_dask.transfer.tuned, serial.transfer.tuned)


def test_a_changed_grid_reuses_what_the_store_holds(atlas_store, tmp_path):
    import sqlite3

    db, design, _, _ = atlas_store
    copy = tmp_path / "c.db"
    with sqlite3.connect(db) as source, sqlite3.connect(copy) as target:
        source.backup(target)
    # A later atlas version with one more noise level: the store's grids are regrouped, not refused.
    wider = replace(design, noise_levels=(0.0, 1.0, 3.0), evolution_noise=(2,))
    seen = []
    with Store.open(copy) as store:
        runs_before = len(store.runs())
        run_atlas(store, wider, make_executor(1), on_progress=lambda p: seen.append((p.done, p.total)))
        reading = read_atlas(store, wider)
        assert len(store.runs()) == runs_before  # the evolution cell (w = 3) is the same run: reused
    assert seen[-1] == (4, 4)  # only the new level's points: 2 ranges × 2 costs
    assert len(reading.phase) == 12 and reading.missing == []
    with Store.open(db, readonly=True) as store:
        before = {(r["monitor_cost"], r["noise"], r["distance_lo"]): r for r in read_atlas(store, design).phase_rows()}
    after = {(r["monitor_cost"], r["noise"], r["distance_lo"]): r for r in reading.phase_rows()}
    assert all(after[key] == row for key, row in before.items())
