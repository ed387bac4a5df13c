"""The report: statistics (ANOVA, the paper's hypotheses) and the study report, in a real browser too."""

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

from monitorgp.language import parse_program
from monitorgp.report.stats import hypotheses, two_way_anova
from monitorgp.sim import TEST_STREAM, trace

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
    # A tiny strategy atlas in the same store: the report shows it.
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
