"""Experiments: files and presets, the runner on every executor, resume, refusal, export."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pandas as pd
import pytest

from monitorgp.config import ConfigError
from monitorgp.experiment import (
    DaskExecutor,
    ProcessExecutor,
    SerialExecutor,
    Store,
    StoreError,
    load_preset,
    parse_experiment,
    run_experiment,
)
from monitorgp.experiment.design import experiment_from_definition

TINY = """
[experiment]
name = "tiny"
noise = [0.2, 1.0]
distances = ["2-10", [1, 4]]
seeds = 2
seed = 5
test_pairs = 12

ga_settings = "paper-literal"

[ga]
population = 40
max_generations = 14
"""


def tiny(text=TINY):
    return parse_experiment(text, "tiny.toml", "tiny")


def snapshot(db):
    """Everything deterministic in a store, keyed by run definition."""
    conn = sqlite3.connect(db)
    runs = {}
    for key, run_id, status, genome, train, test, generations, evaluations, stop in conn.execute(
        "SELECT key, id, status, best_genome, best_fitness, test_fitness, generations, evaluations,"
        " stop_reason FROM runs"
    ):
        logbook = conn.execute(
            "SELECT generation, best, mean, median, best_so_far, mutation_rate, crossover_rate,"
            " evaluations, total_evaluations, stagnation FROM logbook WHERE run_id = ? ORDER BY generation",
            (run_id,)).fetchall()
        retest = conn.execute("SELECT * FROM retests WHERE run_id = ? ORDER BY trial", (run_id,)).fetchall()
        runs[key] = (status, genome, train, test, generations, evaluations, stop, logbook,
                     [r[1:] for r in retest])
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()
    return runs


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ----------------------------------------------------------------------------- files and presets


def test_paper_literal_preset_is_the_specified_study():
    paper = load_preset("paper-literal")
    assert paper.noise_levels == (0.0, 0.2, 1.0, 3.0, 5.0)
    assert paper.distance_ranges == ((1.0, 4.0), (2.0, 10.0), (15.0, 18.0))
    assert paper.seeds_per_cell == 10 and len(paper.runs()) == 150
    ga = paper.ga
    assert (ga.population, ga.mutation_rate, ga.crossover_rate, ga.elite_fraction, ga.tournament_size) == (
        800, 1 / 500, 0.1, 0.1, 2)
    assert (ga.stagnation_limit, ga.max_generations, ga.training_pairs, ga.test_pairs) == (120, 1000, 15, 30)


def test_paper_preset_is_the_paper_grid_with_the_default_ga():
    from monitorgp.evolve import CALIBRATED, CONFIRMED, DEFAULT_GA, POLISHED

    paper, literal = load_preset("paper"), load_preset("paper-literal")
    assert (paper.noise_levels, paper.distance_ranges, paper.seeds_per_cell, paper.ga.test_pairs) == (
        literal.noise_levels, literal.distance_ranges, literal.seeds_per_cell, literal.ga.test_pairs)
    assert paper.ga == DEFAULT_GA == POLISHED and literal.ga != DEFAULT_GA
    confirmed = load_preset("paper-confirmed")  # the default before polishing, the same seeds
    assert confirmed.ga == CONFIRMED
    assert [(s.condition, s.seed) for _, _, s in confirmed.runs()] == [(s.condition, s.seed) for _, _, s in paper.runs()]
    assert load_preset("calibration").ga == CALIBRATED
    # The quick preset does not polish, with every polishing field neutral: its definition is the
    # one written before polishing existed, so a quick store of then resumes.
    quick = load_preset("quick")
    assert (quick.ga.polish_pairs, quick.ga.polish_steps, quick.ga.polish_candidates) == (0, 0, 1)
    assert not [key for key in quick.definition()["ga"] if key.startswith("polish")]


def test_the_resampled_settings_are_reachable_by_name_and_overridable():
    from dataclasses import replace

    from monitorgp.evolve import CALIBRATED, RESAMPLED

    design = tiny(TINY.replace('"paper-literal"', '"resampled"'))
    assert design.ga == replace(RESAMPLED, population=40, max_generations=14, test_pairs=12)
    assert (design.ga.training_noise, design.ga.resample_interval, design.ga.final_selection_unseen) == (
        "resample", 10, True)
    # everything else is the calibrated default's
    assert replace(RESAMPLED, training_noise="fixed", resample_interval=1, final_selection_unseen=False) == CALIBRATED
    with pytest.raises(ConfigError, match="ga_settings.*resampled"):
        tiny(TINY.replace('"paper-literal"', '"resampling"'))


def test_the_replication_sensitivity_experiment_is_the_paper_grid_with_a_larger_obstacle():
    from pathlib import Path

    from monitorgp.evolve import CALIBRATED_V1

    path = Path(__file__).resolve().parents[1] / "docs" / "results-small-obstacle" / "obstacle3" / "experiment.toml"
    sensitivity, paper = parse_experiment(path.read_text(), str(path), "obstacle3"), load_preset("paper")
    assert (sensitivity.noise_levels, sensitivity.distance_ranges) == (paper.noise_levels, paper.distance_ranges)
    assert sensitivity.ga == CALIBRATED_V1  # the calibrated GA of its day
    # It was run when the small-obstacle model was the default: only the obstacle's size differs from it.
    from dataclasses import replace

    from monitorgp.sim import DEFAULT_PARAMS, SMALL_OBSTACLE

    assert sensitivity.sim == replace(SMALL_OBSTACLE, obstacle_size=3.0)
    assert paper.sim == DEFAULT_PARAMS and load_preset("paper", model="small-obstacle").sim == SMALL_OBSTACLE


def test_quick_preset_loads_and_is_small():
    quick = load_preset("quick")
    assert len(quick.runs()) <= 40 and quick.ga.population <= 400


def test_run_seeds_are_distinct_per_cell_and_independent_of_list_order():
    e = tiny()
    seeds = [spec.seed for _, _, spec in e.runs()]
    assert len(set(seeds)) == len(seeds)
    tests = {cell.index: e.test_seed(cell) for cell in e.cells()}
    assert len(set(tests.values())) == len(tests)
    assert all(spec.test_seed == tests[cell.index] for cell, _, spec in e.runs())
    reordered = tiny(TINY.replace("noise = [0.2, 1.0]", "noise = [1.0, 0.2]"))
    by_condition = {(c.condition, r): s.seed for c, r, s in reordered.runs()}
    assert all(by_condition[(c.condition, r)] == s.seed for c, r, s in e.runs())


def test_definition_round_trips_through_the_store_form():
    e = tiny()
    again = experiment_from_definition(e.definition())
    assert again.definition() == e.definition()
    assert [s for _, _, s in again.runs()] == [s for _, _, s in e.runs()]


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("[experiment\nnoise = [0.2]\n", "tiny.toml: invalid TOML"),
        ("[experiment]\nnoise = [0.2]\ndistances = ['2-10']\ncolour = 'red'\n", "[experiment]: unknown field 'colour'"),
        ("[experiment]\nnoise = [0.2]\ndistances = ['2-10']\n[gaa]\n", "unknown table [gaa]"),
        ("[experiment]\nnoise = [-0.2]\ndistances = ['2-10']\n", "[experiment].noise: expected a non-empty list of non-negative numbers"),
        ("[experiment]\nnoise = 0.2\ndistances = ['2-10']\n", "[experiment].noise"),
        ("[experiment]\nnoise = [0.2]\ndistances = ['10-2']\n", "[experiment].distances[0]: LO must not exceed HI"),
        ("[experiment]\nnoise = [0.2]\ndistances = ['ten']\n", "[experiment].distances[0]: expected \"LO-HI\""),
        ("[experiment]\nnoise = [0.2]\ndistances = ['2-10']\nseeds = 0\n", "[experiment].seeds: expected an integer of at least 1"),
        ("[experiment]\nnoise = [0.2]\n", "missing field 'distances'"),
        ("[ga]\npopulation = 10\n", "missing [experiment] table"),
        ("[experiment]\nnoise = [0.2]\ndistances = ['2-10']\n[ga]\npopulation = 1\n", "[ga]: population must be at least 2"),
        ("[experiment]\nnoise = [0.2]\ndistances = ['2-10']\n[ga]\npopulaton = 10\n", "[ga]: unknown field 'populaton'"),
        ("[experiment]\nnoise = [0.2]\ndistances = ['2-10']\n[sim]\nmonitor_cost = 'x'\n", "[sim].monitor_cost: expected a number"),
        ("[experiment]\nname = 'bad name!'\nnoise = [0.2]\ndistances = ['2-10']\n", "[experiment].name"),
    ],
)
def test_experiment_file_errors_name_the_field_and_the_expected_form(text, fragment):
    with pytest.raises(ConfigError) as info:
        tiny(text)
    assert fragment in str(info.value)
    assert str(info.value).startswith("tiny.toml")
    assert "\n" not in str(info.value)


# ----------------------------------------------------------------------------- the runner


def test_every_executor_stores_the_same_results(tmp_path):
    e = tiny()
    results = {}
    executors = {"serial": SerialExecutor(), "pool": ProcessExecutor(2), "dask": DaskExecutor("local", 2)}
    for name, executor in executors.items():
        db = tmp_path / f"{name}.db"
        try:
            with Store.open(db) as store:
                run_experiment(store, e, executor, checkpoint_every=4)
        finally:
            executor.close()
        results[name] = snapshot(db)
    assert len(results["serial"]) == len(e.runs())
    assert all(run[0] == "finished" for run in results["serial"].values())
    assert results["pool"] == results["serial"]
    assert results["dask"] == results["serial"]


def test_an_external_dask_scheduler(tmp_path):
    from distributed import LocalCluster

    e = tiny()
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None) as cluster:
        executor = DaskExecutor(cluster.scheduler_address, 2)
        assert executor.workers == 2
        try:
            with Store.open(tmp_path / "d.db") as store:
                run_experiment(store, e, executor)
        finally:
            executor.close()
    with Store.open(tmp_path / "s.db") as store:
        run_experiment(store, e, SerialExecutor())
    assert snapshot(tmp_path / "d.db") == snapshot(tmp_path / "s.db")


def test_starting_again_skips_finished_runs(tmp_path):
    e = tiny()
    db = tmp_path / "r.db"
    with Store.open(db) as store:
        run_experiment(store, e, SerialExecutor())
    before = snapshot(db)
    seen = []
    with Store.open(db) as store:
        run_experiment(store, e, SerialExecutor(), on_progress=lambda p: seen.append((p.done, p.total)))
    assert seen[-1] == (len(e.runs()), len(e.runs())) and seen[0][0] == len(e.runs())
    assert snapshot(db) == before


def test_a_changed_experiment_is_refused_and_nothing_is_written(tmp_path):
    db = tmp_path / "r.db"
    with Store.open(db) as store:
        run_experiment(store, tiny(), SerialExecutor())
    before = snapshot(db)
    changed = tiny(TINY.replace("seeds = 2", "seeds = 3"))
    with Store.open(db) as store, pytest.raises(StoreError, match=r"different definition \(seeds: stored 2, now 3\)"):
        run_experiment(store, changed, SerialExecutor())
    assert snapshot(db) == before
    # Several changes: the first, and how many more.
    changed = tiny(TINY.replace("seeds = 2", "seeds = 3").replace("seed = 5", "seed = 6"))
    with Store.open(db) as store, pytest.raises(StoreError, match=r"\(seed: stored 5, now 6; and 1 more field\)"):
        run_experiment(store, changed, SerialExecutor())
    # A field the stored definition lacks (one stored by a version before the field) is named so.
    with sqlite3.connect(db) as conn:
        stored = json.loads(conn.execute("SELECT definition FROM experiments WHERE name = 'tiny'").fetchone()[0])
        del stored["ga"]["test_pairs"]
        conn.execute("UPDATE experiments SET definition = ? WHERE name = 'tiny'", (json.dumps(stored),))
    with Store.open(db) as store, pytest.raises(StoreError, match=r"\(ga.test_pairs: not stored, now 12\)"):
        run_experiment(store, tiny(), SerialExecutor())
    other = tiny(TINY.replace('name = "tiny"', 'name = "other"'))
    with Store.open(db) as store:
        run_experiment(store, other, SerialExecutor())  # another name: its own experiment, runs shared
        assert len(store.experiments()) == 2
        assert len(store.runs()) == len(tiny().runs())


# ----------------------------------------------------------------------------- the command line


def command(*args):
    exe = os.path.join(os.path.dirname(sys.executable), "monitorgp")
    return [exe, *args] if os.path.exists(exe) else [sys.executable, "-m", "monitorgp", *args]


def write_tiny(tmp_path, text=TINY):
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def finished_runs(db):
    try:
        conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1)
        try:
            return conn.execute("SELECT count(*) FROM runs WHERE status = 'finished'").fetchone()[0]
        finally:
            conn.close()
    except sqlite3.Error:
        return 0


def test_killing_the_process_tree_and_starting_again_gives_the_same_results(tmp_path):
    text = TINY.replace("population = 40", "population = 120").replace("max_generations = 14", "max_generations = 60")
    path = write_tiny(tmp_path, text)
    straight = tmp_path / "straight.db"
    subprocess.run(command("experiment", str(path), "--db", str(straight), "--workers", "1", "--quiet"),
                   check=True, capture_output=True, timeout=600)
    killed = tmp_path / "killed.db"
    process = subprocess.Popen(command("experiment", str(path), "--db", str(killed), "--workers", "2", "--quiet",
                                       "--checkpoint-every", "3"),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 300
    while finished_runs(killed) < 2 and process.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    assert process.poll() is None, "the experiment finished before it could be killed"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    partial = snapshot(killed)
    assert any(run[0] == "running" for run in partial.values())
    subprocess.run(command("experiment", str(path), "--db", str(killed), "--workers", "2", "--quiet"),
                   check=True, capture_output=True, timeout=600)
    assert snapshot(killed) == snapshot(straight)


def test_workers_end_when_the_coordinator_is_killed_alone(tmp_path):
    """A pool's workers would otherwise wait for work forever once their coordinator is gone."""
    text = TINY.replace("population = 40", "population = 120").replace("max_generations = 14", "max_generations = 60")
    path = write_tiny(tmp_path, text)
    db = tmp_path / "r.db"
    process = subprocess.Popen(command("experiment", str(path), "--db", str(db), "--workers", "2", "--quiet"),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 300
    while finished_runs(db) < 1 and process.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    assert process.poll() is None, "the experiment finished before it could be killed"
    process.kill()  # the coordinator only: its workers are not signalled
    process.wait()
    deadline = time.time() + 30
    while time.time() < deadline:
        try:
            os.killpg(process.pid, 0)  # is any process of the session left?
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.killpg(process.pid, signal.SIGKILL)
        raise AssertionError("workers outlived their coordinator by 30 s")


def test_experiment_status_and_export(tmp_path):
    path = write_tiny(tmp_path)
    db = tmp_path / "r.db"
    done = subprocess.run(command("experiment", str(path), "--db", str(db), "--workers", "1"),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "best run of each cell" in done.stdout and "2/2" in done.stdout
    status = subprocess.run(command("status", "--db", str(db)), capture_output=True, text=True, timeout=120)
    assert status.returncode == 0
    assert "experiment tiny: 8 of 8 runs finished" in status.stdout
    # the cost of each cell's runs in commands executed, the same on any machine
    with Store.open(db, readonly=True) as store:
        by_cell: dict = {}
        for cell, _, record in store.experiment_runs(store.experiments()[0]["id"]):
            by_cell.setdefault(cell, []).append(record.commands)
    from monitorgp.cli.common import command_count

    assert "cmd: the commands a finished run's trials executed" in status.stdout
    for commands in by_cell.values():
        assert all(c > 0 for c in commands)
        last_column = [line.split()[-1] for line in status.stdout.splitlines() if line.strip()]
        assert command_count(sum(commands) / len(commands)) in last_column, status.stdout
    # A second experiment registered and not started: its runs have no counts yet.
    waiting = tiny(TINY.replace('name = "tiny"', 'name = "waiting"').replace("seed = 5", "seed = 6"))
    with Store.open(db) as store:
        store.register_experiment(waiting.definition(), waiting.description,
                                  [(cell.index, replicate, spec.definition()) for cell, replicate, spec in waiting.runs()])
    for fmt in ("csv", "parquet"):
        out = tmp_path / fmt
        done = subprocess.run(command("export", "--db", str(db), "--format", fmt, "--out", str(out)),
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        read = pd.read_csv if fmt == "csv" else pd.read_parquet
        every = read(out / f"runs.{fmt}")
        assert len(every) == 16 and every.loc[every["experiment"] == "waiting", "generations"].isna().all()
        if fmt == "csv":  # the counts are written as integers, not as 480.0
            header, *lines = (out / "runs.csv").read_text().splitlines()
            first = dict(zip(header.split(","), lines[0].split(","), strict=False))
            assert first["experiment"] == "tiny" and first["generations"].isdigit() and first["trials"].isdigit()
        runs = every[every["experiment"] == "tiny"]
        assert len(runs) == 8 and set(runs["cell"]) == {0, 1, 2, 3}
        assert (runs["commands"] > runs["trials"]).all()
        assert (runs["status"] == "finished").all()
        logbooks = read(out / f"logbooks.{fmt}")
        assert len(logbooks) == sum(runs["generations"] + 1)
        retests = read(out / f"retests.{fmt}")
        assert len(retests) == 8 * 12
        cells = read(out / f"cells.{fmt}")
        assert len(cells) == 8 and (cells["experiment"] == "waiting").sum() == 4
        cells = cells[cells["experiment"] == "tiny"]
        assert len(cells) == 4 and {"test_fitness", "monitor_cost", "pr_share", "pr_constant"} <= set(cells.columns)
        best = runs.loc[runs.groupby("cell")["train_fitness"].idxmax()]
        assert list(cells.sort_values("cell")["test_fitness"]) == pytest.approx(list(best.sort_values("cell")["test_fitness"]))


def test_status_of_a_partly_run_experiment(tmp_path):
    e = tiny()
    db = tmp_path / "r.db"

    class Stop(Exception):
        pass

    reports_after_first = []

    def stop_after_first(progress):
        # In-process, the next run's first chunk is computed when it is launched; the report after
        # it has been stored comes one report after the first run finished.
        if progress.done >= 1:
            reports_after_first.append(progress.done)
            if len(reports_after_first) == 2:
                raise Stop

    with Store.open(db) as store, pytest.raises(Stop):
        run_experiment(store, e, SerialExecutor(), checkpoint_every=4, on_progress=stop_after_first)
    status = subprocess.run(command("status", "--db", str(db)), capture_output=True, text=True, timeout=120)
    assert status.returncode == 0
    assert "1 of 8 runs finished, 1 started and unfinished" in status.stdout
    assert "6 not started" in status.stdout


@pytest.mark.parametrize(
    ("contents", "fragment"),
    [
        ("[experiment\n", "invalid TOML"),
        ("[experiment]\nnoise = [0.2]\ndistances = ['2-10']\nfoo = 1\n", "unknown field 'foo'"),
        ("[experiment]\nnoise = [0.2]\ndistances = ['2-10']\n[ga]\nmutation_rate = -1\n", "mutation_rate"),
    ],
)
def test_bad_experiment_files_write_nothing(tmp_path, contents, fragment):
    path = write_tiny(tmp_path, contents)
    db = tmp_path / "r.db"
    done = subprocess.run(command("experiment", str(path), "--db", str(db)), capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.startswith("monitorgp: error: ") and done.stderr.count("\n") == 1
    assert fragment in done.stderr and "Traceback" not in done.stderr
    assert not db.exists()


def test_stores_of_another_version_and_foreign_files_are_refused(tmp_path):
    path = write_tiny(tmp_path)
    db = tmp_path / "r.db"
    Store.open(db).close()
    conn = sqlite3.connect(db)
    conn.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    conn.commit()
    conn.close()
    before = digest(db)
    for args in (("experiment", str(path)), ("status",), ("export", "--out", str(tmp_path / "x"))):
        done = subprocess.run(command(*args, "--db", str(db)), capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and "schema version 1" in done.stderr and done.stderr.count("\n") == 1
    assert digest(db) == before
    assert not (tmp_path / "x").exists()
    missing = subprocess.run(command("status", "--db", str(tmp_path / "none.db")), capture_output=True, text=True)
    assert missing.returncode == 2 and "no such results database" in missing.stderr
    assert not (tmp_path / "none.db").exists()


def test_a_locked_store_is_reported(tmp_path):
    path = write_tiny(tmp_path)
    db = tmp_path / "r.db"
    Store.open(db).close()
    holder = sqlite3.connect(db, isolation_level=None)
    holder.execute("BEGIN EXCLUSIVE")
    try:
        done = subprocess.run(command("experiment", str(path), "--db", str(db)), capture_output=True,
                              text=True, timeout=120)
    finally:
        holder.execute("ROLLBACK")
        holder.close()
    assert done.returncode == 2 and "locked by another process" in done.stderr
    assert done.stderr.count("\n") == 1
    with Store.open(db) as store:
        assert store.runs() == [] and store.experiments() == []


def test_an_unreachable_scheduler_is_reported_and_nothing_is_written(tmp_path):
    path = write_tiny(tmp_path)
    db = tmp_path / "r.db"
    done = subprocess.run(command("experiment", str(path), "--db", str(db), "--scheduler", "tcp://127.0.0.1:9"),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in done.stderr
    assert done.stderr.count("\n") == 1
    assert not db.exists()


def test_the_quick_preset_learns_in_every_cell(tmp_path):
    db = tmp_path / "quick.db"
    done = subprocess.run(command("reproduce", "--quick", "--db", str(db), "--workers", "2",
                                  "--out", str(tmp_path / "report")),  # not into the working directory
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "report" / "report.html").is_file()
    from monitorgp.studies.summary import select_experiment, summarize

    with Store.open(db, readonly=True) as store:
        experiment_id, design = select_experiment(store, "quick")
        cells = summarize(store, experiment_id, design)
    assert all(c.complete for c in cells)
    for c in cells:
        assert c.test_fitness > c.nothing_fitness, c.condition.label()


def test_stored_definitions_without_newer_ga_fields_keep_their_old_behaviour():
    definition = tiny().definition()
    for field in ("insert_weight", "delete_weight", "eva3_share", "training_closeness_scale"):
        definition["ga"].pop(field)
    old = experiment_from_definition(definition)
    assert (old.ga.insert_weight, old.ga.delete_weight, old.ga.eva3_share, old.ga.training_closeness_scale) == (
        0.0, 0.0, 0.25, None)


def test_a_setting_added_later_leaves_the_keys_of_stored_runs_unchanged_while_it_is_neutral():
    from dataclasses import replace

    from monitorgp.evolve import CALIBRATED, stored_params
    from monitorgp.experiment import RunSpec
    from monitorgp.experiment.store import definition_key
    from monitorgp.sim import Condition

    condition = Condition(0.2, (2.0, 10.0))
    before = RunSpec(condition, 5, replace(CALIBRATED, reading_niche_fraction=0.0))  # behaves as before the niche
    assert "reading_niche_fraction" not in before.definition()["ga"]  # so its definition, and key, are as then
    # A stored definition is read on top of the stored base: the missing field means "no niche".
    assert stored_params(before.definition()["ga"]) == before.params
    calibrated = RunSpec(condition, 5, CALIBRATED)
    assert calibrated.definition()["ga"]["reading_niche_fraction"] == CALIBRATED.reading_niche_fraction > 0
    assert stored_params(calibrated.definition()["ga"]) == CALIBRATED
    assert definition_key(calibrated.definition()) != definition_key(before.definition())


def test_an_experiment_of_too_many_runs_is_refused_naming_the_file():
    from monitorgp.config import ConfigError

    text = "[experiment]\nnoise = [0.0, 1.0]\ndistances = ['1-4']\nseeds = 60000\n"
    with pytest.raises(ConfigError, match=r"big.toml \[experiment\]: at most 100000 runs"):
        parse_experiment(text, "big.toml", "big")
    with pytest.raises(ConfigError, match=r"budget.toml: training_pairs: .* noise table"):
        parse_experiment("[experiment]\nnoise = [0.0]\ndistances = ['1-4']\n[sim]\nstep_budget = 10000000\n",
                         "budget.toml", "budget")


def test_warm_ups_compile_each_part_and_come_before_any_run():
    import math

    from monitorgp.experiment.runner import warm_up, warm_up_tasks
    from monitorgp.yardsticks import study

    tasks = warm_up_tasks()
    assert [t.args for t in tasks] == [("evaluator",), ("variation",)]
    assert all(math.isinf(t.distance) for t in tasks)  # queued before the longest run
    for task in tasks:
        task.fn(*task.args)
    study.warm_up()
    with pytest.raises(ValueError, match="unknown part"):
        warm_up("kernel")
