"""Analysis: the effective program, the strategy reader, statistics, the report in a real browser."""

from __future__ import annotations

import html
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from conftest import program
from monitorgp import strategies
from monitorgp.language import format_program, parse_program, random_batch
from monitorgp.reading.program import describe, liveness, move_dependence, simplify
from monitorgp.reading.strategy import read_strategy
from monitorgp.report.stats import hypotheses, two_way_anova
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


# ----------------------------------------------------------------------------- statistics


def test_two_way_anova_matches_a_hand_computation():
    rng = np.random.default_rng(0)
    noise, distance, n = [0.0, 1.0, 5.0], [2.5, 16.5], 4
    rows = []
    for i, w in enumerate(noise):
        for j, d in enumerate(distance):
            for _ in range(n):
                rows.append({"noise": w, "distance": d, "fitness": 1000 + 30 * i - 50 * j + 10 * i * j + rng.normal(0, 8)})
    frame = pd.DataFrame(rows)
    anova = two_way_anova(frame)
    y = frame["fitness"].to_numpy()
    grand = y.mean()
    cell = frame.groupby(["noise", "distance"])["fitness"].mean()
    a = frame.groupby("noise")["fitness"].mean()
    b = frame.groupby("distance")["fitness"].mean()
    ss_a = n * len(distance) * ((a - grand) ** 2).sum()
    ss_b = n * len(noise) * ((b - grand) ** 2).sum()
    ss_cells = n * ((cell - grand) ** 2).sum()
    ss_ab = ss_cells - ss_a - ss_b
    ss_e = ((y - frame.groupby(["noise", "distance"])["fitness"].transform("mean")) ** 2).sum()
    df_a, df_b, df_ab, df_e = 2, 1, 2, len(y) - 6
    for effect, ss, df in (("noise", ss_a, df_a), ("distance", ss_b, df_b), ("noise × distance", ss_ab, df_ab)):
        row = anova.row(effect)
        F = (ss / df) / (ss_e / df_e)
        assert row.sum_sq == pytest.approx(ss, rel=1e-9)
        assert pytest.approx(F, rel=1e-9) == row.F
        assert row.p == pytest.approx(stats.f.sf(F, df, df_e), rel=1e-6)
        assert row.eta_sq == pytest.approx(ss / ((y - grand) ** 2).sum(), rel=1e-9)
        assert row.partial_eta_sq == pytest.approx(ss / (ss + ss_e), rel=1e-9)
    assert anova.row("residual").sum_sq == pytest.approx(ss_e, rel=1e-9)
    assert "depends on the noise level" in anova.reading and "rises as it grows" in anova.reading
    assert "falls as it grows" in anova.reading  # the distance


def test_anova_needs_two_levels_and_tests_no_interaction_without_replication():
    one_run = pd.DataFrame({"noise": [0, 0, 1, 1], "distance": [1, 2, 1, 2], "fitness": [1.0, 2.0, 3.5, 4.0]})
    assert two_way_anova(one_run).model == "noise + distance"
    with pytest.raises(ValueError):
        two_way_anova(one_run[one_run["noise"] == 0])


def runs_for(families_by_cell, pr_constants=None):
    out = []
    for (w, d), fams in families_by_cell.items():
        for k, families in enumerate(fams):
            constant = (pr_constants or {}).get((w, d), [math.nan] * len(fams))[k]
            out.append({"noise": w, "distance": d, "families": families, "pr_constant": constant,
                        "pr_share": 0.9 if not math.isnan(constant) else 0.0})
    return out


def test_hypothesis_verdicts_follow_the_evidence():
    runs = runs_for({(0.0, (1, 4)): [["monitors once"]] * 3, (0.0, (15, 18)): [["DPR"]] * 3,
                     (1.0, (1, 4)): [["PR"]] * 3, (1.0, (15, 18)): [["PR"]] * 3},
                    {(1.0, (1, 4)): [0.3, 0.28, 0.31], (1.0, (15, 18)): [0.35, 0.33, 0.3],
                     (0.0, (15, 18)): [0.6, 0.65, 0.7]})
    h1, h2, h3 = hypotheses(runs)
    assert h1.verdict == "confirmed for short paths only"
    assert h2.verdict == "confirmed" and h2.details["rho"] < 0
    assert h3.verdict == "not confirmed" and "No run" in h3.evidence
    rising = runs_for({(0.0, (2, 10)): [["PR"]] * 3, (1.0, (2, 10)): [["PR"]] * 3},
                      {(0.0, (2, 10)): [0.3, 0.3, 0.31], (1.0, (2, 10)): [0.5, 0.52, 0.5]})
    assert hypotheses(rising)[1].verdict == "not confirmed"
    assert hypotheses(rising)[0].verdict == "not confirmed"


# ----------------------------------------------------------------------------- the report


def command(*args):
    exe = os.path.join(os.path.dirname(sys.executable), "monitorgp")
    return [exe, *args] if os.path.exists(exe) else [sys.executable, "-m", "monitorgp", *args]


EXPERIMENT = """
[experiment]
name = "small"
description = "A <b>small</b> study & a <script>document.title='hacked'</script> test"
noise = [0.0, 1.0]
distances = ["1-4", "2-10"]
seeds = 3
seed = 2
test_pairs = 20
[ga]
population = 60
max_generations = 30
"""


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("report")
    (folder / "small.toml").write_text(EXPERIMENT)
    db = folder / "r.db"
    done = subprocess.run(command("experiment", str(folder / "small.toml"), "--db", str(db), "--workers", "1", "--quiet"),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    # A tiny strategy atlas in the same store: the report shows it (issue 16).
    from monitorgp.atlas import run_atlas
    from monitorgp.experiment import Store, make_executor
    from tiny_atlas import tiny_design

    with Store.open(db) as store:
        run_atlas(store, tiny_design("small"), make_executor(1))
    done = subprocess.run(command("report", "--db", str(db), "--out", str(folder / "out")),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "report written to" in done.stdout
    return folder


def test_report_files_and_markdown(report_dir):
    out = report_dir / "out"
    for name in ("report.html", "summary.md", "monitoring_cost.png", "pr_share.png", "fitness_interaction.png",
                 "logbooks.png", "trajectories_cell00.png", "trajectories_cell03.png"):
        assert (out / name).stat().st_size > 1000, name
    markdown = (out / "summary.md").read_text()
    assert "## Two-way ANOVA" in markdown and "## Hypotheses" in markdown and "| 1–4 |" in markdown
    page = (out / "report.html").read_text()
    assert "<script>" not in page  # the description is shown escaped, never run
    assert "&lt;script&gt;" in page
    assert "<=" not in page  # program text such as IF EVA 3 <= c is escaped too
    import html as html_module

    from monitorgp.experiment import Store
    from monitorgp.reading.program import describe as describe_program

    with Store.open(report_dir / "r.db", readonly=True) as store:
        programs = [r.best_program for r in store.runs()]
    shown = [describe_program(parse_program(p)).effective for p in programs]
    assert any(html_module.escape(text) in page for text in shown)


def test_report_counts_strategy_families_over_all_runs(report_dir):
    from monitorgp.experiment import Store
    from monitorgp.report.study import analyse_study, family_counts
    from monitorgp.studies.summary import select_experiment

    markdown = (report_dir / "out" / "summary.md").read_text()
    assert "## Strategy families among all runs" in markdown
    with Store.open(report_dir / "r.db", readonly=True) as store:
        experiment_id, experiment = select_experiment(store)
        study = analyse_study(store, experiment_id, experiment)
        counts = family_counts(study)
        assert [n for _, _, n in counts] == [3, 3, 3, 3]
        by_cell = {cell.index: cell for cell in experiment.cells()}
        for (label, families, _), cell in zip(counts, study.cells, strict=True):
            assert f"| {label} | 3 | {families['no monitoring']} |" in markdown
            test = by_cell[cell.index].condition.trials(experiment.test_seed(by_cell[cell.index]), 20, experiment.sim,
                                                        stream=TEST_STREAM)
            sensorless = 0
            for index, _, record in store.experiment_runs(experiment_id):
                if index == cell.index:
                    traced = trace(parse_program(record.best_program), test, experiment.sim)
                    sensorless += all(t.measures["readings"] == 0 for t in traced)
            assert families["no monitoring"] == sensorless, label


def test_report_marks_each_cell_by_the_one_agreement_rule(report_dir):
    from monitorgp.experiment import Store
    from monitorgp.report.study import agreement_text, analyse_study
    from monitorgp.studies import paper
    from monitorgp.studies.summary import select_experiment

    markdown = (report_dir / "out" / "summary.md").read_text()
    with Store.open(report_dir / "r.db", readonly=True) as store:
        experiment_id, experiment = select_experiment(store)
        study = analyse_study(store, experiment_id, experiment)
    agreeing = 0
    for cell in study.cells:
        reading = study.strategies[cell.index]
        agrees = paper.agrees(paper.reader_class(reading.families), cell.condition.noise, cell.condition.distance)
        agreeing += agrees
        assert f"{'✓' if agrees else '✗'} {reading.text}" in markdown
    assert agreement_text(study).startswith(f"{agreeing} of 4 cells agree with Table 1")
    assert agreement_text(study) in markdown
    assert html.escape(agreement_text(study)) in (report_dir / "out" / "report.html").read_text()


def find_browser():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def test_report_page_in_headless_chromium(report_dir):
    browser_path = find_browser()
    if browser_path is None:
        if os.environ.get("MONITORGP_REQUIRE_BROWSER"):
            pytest.fail("no Chromium found, but MONITORGP_REQUIRE_BROWSER is set")
        pytest.skip("no Chromium on this machine (.ci/run installs Debian's chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=browser_path, args=[
            "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--no-first-run"])
        page = browser.new_page()
        problems = []
        page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: problems.append(str(e)))
        page.on("requestfailed", lambda r: problems.append(f"failed: {r.url[:80]}"))
        page.goto((report_dir / "out" / "report.html").as_uri())
        page.wait_for_load_state("load")
        images = page.eval_on_selector_all("img", "els => els.map(e => [e.complete, e.naturalWidth])")
        page_alts = page.eval_on_selector_all("img", "els => els.map(e => e.alt)")
        title = page.title()
        text = page.inner_text("body")
        browser.close()
    assert problems == []
    assert len(images) >= 4 + 4 + 2  # four study figures, a trajectory figure per cell, two atlas maps
    assert all(complete and width > 0 for complete, width in images)
    assert title == "small — monitorgp report"  # the description's script never ran
    assert "<script>document.title='hacked'</script>" in text  # shown as text
    assert "Strategy of each cell's best program" in text and "Two-way ANOVA" in text
    assert "Strategy atlas" in text and "Best tuned family at the 8 grid points" in text
    alts = page_alts
    assert "Atlas: the best tuned family, its lead and the Bayes policy's value" in alts
    assert "Atlas: where evolution finds the optimum" in alts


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


def test_report_refuses_stores_without_results(tmp_path):
    from monitorgp.experiment import Store, parse_experiment
    from monitorgp.experiment.runner import run_experiment  # noqa: F401

    empty = tmp_path / "empty.db"
    Store.open(empty).close()
    done = subprocess.run(command("report", "--db", str(empty), "--out", str(tmp_path / "o")), capture_output=True, text=True)
    assert done.returncode == 2 and "holds no experiment" in done.stderr and done.stderr.count("\n") == 1
    unfinished = tmp_path / "unfinished.db"
    e = parse_experiment(EXPERIMENT, "x", "x")
    with Store.open(unfinished) as store:
        store.register_experiment(e.definition(), e.description, [(c.index, r, s.definition()) for c, r, s in e.runs()])
    done = subprocess.run(command("report", "--db", str(unfinished), "--out", str(tmp_path / "o")), capture_output=True, text=True)
    assert done.returncode == 2 and "no finished run yet (0 of 12)" in done.stderr
    missing = subprocess.run(command("report", "--db", str(tmp_path / "nope.db")), capture_output=True, text=True)
    assert missing.returncode == 2 and "no such results database" in missing.stderr
    assert not (tmp_path / "o").exists()


def test_a_partial_study_says_what_is_missing(tmp_path):
    from monitorgp.experiment import SerialExecutor, Store, parse_experiment, run_experiment
    from monitorgp.report.study import analyse_study, write_report

    e = parse_experiment(EXPERIMENT.replace("seeds = 3", "seeds = 1"), "x", "x")

    class Stop(Exception):
        pass

    def stop_after_two(progress):
        if progress.done >= 2:
            raise Stop

    with Store.open(tmp_path / "r.db") as store:
        with pytest.raises(Stop):
            run_experiment(store, e, SerialExecutor(), on_progress=stop_after_two)
        study = analyse_study(store, store.experiments()[0]["id"], e)
    assert len(study.missing) == 2
    paths = write_report(study, tmp_path / "out")
    page = paths["html"].read_text()
    assert "Cells with no finished run (shown as missing)" in page and "No finished run yet." in page
    assert "not run yet" in paths["markdown"].read_text()
