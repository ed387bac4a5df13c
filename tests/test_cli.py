"""The command line, end to end: outputs, JSON shape, plots, and one-line errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from monitorgp import strategies
from monitorgp.cli import run
from monitorgp.language import format_program
from monitorgp.sim import DEFAULT_PARAMS


def cli(capsys, *args):
    status = run(list(args))
    out, err = capsys.readouterr()
    return status, out, err


def test_simulate_json_has_the_documented_shape(capsys):
    status, out, err = cli(capsys, "simulate", "pr", "--noise", "0.2", "--distance", "2-10",
                           "--pairs", "4", "--seed", "7", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["program"] == format_program(strategies.load("pr"))
    assert data["noise"] == 0.2 and data["distance"] == [2.0, 10.0] and data["seed"] == 7
    assert len(data["trials"]) == 4
    for trial in data["trials"]:
        for key in ("start_distance", "final_distance", "hits", "monitors", "monitor_cost",
                    "energy", "steps", "fitness"):
            assert key in trial
        assert 2 <= trial["start_distance"] <= 10
        assert "events" not in trial
    mean = sum(t["fitness"] for t in data["trials"]) / 4
    assert data["mean_fitness"] == pytest.approx(mean)


def test_simulate_trace_lists_events_with_readings(capsys, tmp_path):
    path = tmp_path / "prog.mgp"
    path.write_text("MAIN:\n  SETCOURSEGOAL\n  MONITOR EVA 3\n  LOOP EVA 3 TIMES\n  MOVE\n")
    status, out, _ = cli(capsys, "simulate", str(path), "--distance", "5", "--noise", "0",
                         "--pairs", "2", "--json", "--trace")
    assert status == 0
    data = json.loads(out)
    assert data["distance"] == [5.0, 5.0]
    for trial in data["trials"]:
        events = trial["events"]
        assert [e["op"] for e in events[:3]] == ["SETCOURSEGOAL", "MONITOR", "LOOP EVA"]
        assert events[1]["value"] == pytest.approx(5.0)
        assert len(events) == trial["steps"] == 3 + 5
        assert trial["monitors"] == 1 and trial["monitor_cost"] == DEFAULT_PARAMS.monitor_cost


def test_simulate_is_reproducible_and_seed_dependent(capsys):
    runs = [json.loads(cli(capsys, "simulate", "pr", "--seed", str(s), "--json")[1]) for s in (1, 1, 2)]
    assert runs[0] == runs[1]
    assert runs[0]["trials"] != runs[2]["trials"]


def test_simulate_human_output_has_a_table_and_summary(capsys):
    status, out, _ = cli(capsys, "simulate", "dpr", "--pairs", "3")
    assert status == 0
    assert "MAIN:" in out and "fitness" in out
    assert "mean fitness" in out and "over 3 trials" in out


def test_simulate_plot_writes_a_png(capsys, tmp_path):
    target = tmp_path / "paths.png"
    status, out, err = cli(capsys, "simulate", "pr", "--pairs", "3", "--plot", str(target))
    assert status == 0, err
    data = target.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_show_prints_canonical_text(capsys, tmp_path):
    path = tmp_path / "p.mgp"
    path.write_text("setcoursegoal\n  loop 3 times # comment\nmove\n")
    status, out, _ = cli(capsys, "show", str(path))
    assert status == 0
    assert out == "MAIN:\n  SETCOURSEGOAL\n  LOOP 3 TIMES\n  MOVE\n"


def test_random_is_seeded_and_parses_back(capsys):
    a = cli(capsys, "random", "--seed", "5")[1]
    b = cli(capsys, "random", "--seed", "5")[1]
    c = cli(capsys, "random", "--seed", "6")[1]
    assert a == b != c
    from monitorgp.language import parse_program

    assert format_program(parse_program(a)) == a


def test_strategies_lists_the_reference_programs(capsys):
    status, out, _ = cli(capsys, "strategies")
    assert status == 0
    for name in strategies.names():
        assert name in out


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["simulate", "pr", "--noise", "-0.5"], "--noise"),
        (["simulate", "pr", "--noise", "nan"], "--noise"),
        (["simulate", "pr", "--distance", "10-2"], "LO must not exceed HI"),
        (["simulate", "pr", "--distance", "abc"], "--distance"),
        (["simulate", "pr", "--distance", "0-4"], "positive"),
        (["simulate", "pr", "--pairs", "0"], "--pairs"),
        (["simulate", "pr", "--pairs", "-3"], "--pairs"),
        (["simulate", "pr", "--pairs", "many"], "--pairs"),
        (["simulate", "no/such/file.mgp"], "no such program file"),
        (["simulate", "pr", "--plot", "out.jpg"], "--plot"),
        (["simulate", "pr", "--plot", "/nonexistent-dir/x.png"], "--plot"),
        (["simulate", "pr", "--frobnicate"], "No such option"),
        (["random", "--length", "0"], "--length"),
        (["show"], "Missing argument"),
    ],
)
def test_bad_input_is_one_line_and_status_2(capsys, args, fragment):
    status, out, err = cli(capsys, *args)
    assert status == 2
    assert err.startswith("monitorgp: error: ")
    assert err.count("\n") == 1
    assert fragment in err
    assert "Traceback" not in err


def test_malformed_program_file_names_file_and_line(capsys, tmp_path):
    path = tmp_path / "bad.mgp"
    path.write_text("MAIN:\n  MOVE\n  LOOP 12 TIMES\n")
    status, _, err = cli(capsys, "simulate", str(path))
    assert status == 2
    assert f"{path}:3:" in err and "LOOP count 12" in err


def test_binary_and_unreadable_files(capsys, tmp_path):
    binary = tmp_path / "blob.mgp"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    status, _, err = cli(capsys, "simulate", str(binary))
    assert status == 2 and "not a text file" in err
    status, _, err = cli(capsys, "show", str(tmp_path))
    assert status == 2 and "is a directory" in err
    if os.geteuid() != 0:  # root reads anything
        locked = tmp_path / "locked.mgp"
        locked.write_text("MOVE\n")
        locked.chmod(0)
        status, _, err = cli(capsys, "show", str(locked))
        assert status == 2 and "cannot read" in err


def test_installed_console_script_reports_errors_without_traceback(tmp_path):
    bad = tmp_path / "bad.mgp"
    bad.write_text("MAIN:\n  FLY\n")
    exe = os.path.join(os.path.dirname(sys.executable), "monitorgp")
    command = [exe] if os.path.exists(exe) else [sys.executable, "-m", "monitorgp"]
    done = subprocess.run([*command, "simulate", str(bad)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip().startswith("monitorgp: error: ")
    assert f"{bad}:2:" in done.stderr and "Traceback" not in done.stderr
    ok = subprocess.run([*command, "show", "pr"], capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and ok.stdout.startswith("MAIN:")


# ----------------------------------------------------------------------------- evolve


def test_evolve_json_reports_the_run_and_resumes_finished_runs(capsys, tmp_path):
    db = tmp_path / "r.db"
    args = ["evolve", "--noise", "0.2", "--distance", "2-10", "--seed", "3", "--population", "40",
            "--max-generations", "12", "--db", str(db), "--json"]
    status, out, err = cli(capsys, *args)
    assert status == 0, err
    first = json.loads(out)
    for key in ("best_program", "train_fitness", "test_fitness", "generations", "seed"):
        assert key in first
    assert first["generations"] == 12 and first["seed"] == 3
    assert first["parameters"]["ga"]["population"] == 40
    assert first["trials"] > first["evaluations"] > 0
    assert first["commands"] > first["trials"]  # more than one command a trial
    # The default reports the result's fitness on pairs the search never saw, beside train_fitness.
    assert isinstance(first["reported_fitness"], float) and first["reported_fitness"] != first["train_fitness"]
    status, out, _ = cli(capsys, *args)  # the same arguments: the stored run, not a new one
    assert json.loads(out) == first
    # Without report pairs the search is the same, and nothing is reported. (Not so the polished
    # result: polishing's pairs follow the report's in the training stream.)
    confirmed = [*args[:-1], "--ga-settings", "confirmed", "--json"]
    status, out, err = cli(capsys, *confirmed)
    assert status == 0, err
    reported = json.loads(out)
    status, out, err = cli(capsys, *confirmed[:-1], "--set", "report_pairs=0", "--json")
    assert status == 0, err
    unreported = json.loads(out)
    assert unreported["best_program"] == reported["best_program"]
    assert unreported["train_fitness"] == reported["train_fitness"]
    assert unreported["reported_fitness"] is None and reported["reported_fitness"] is not None


def test_evolve_human_output_ends_with_the_program_and_fitness(capsys, tmp_path):
    status, out, err = cli(capsys, "evolve", "--population", "30", "--max-generations", "5",
                           "--db", str(tmp_path / "r.db"))
    assert status == 0, err
    assert out.startswith("MAIN:")
    assert "training fitness" in out and "test fitness" in out and "5 generations" in out


def test_evolve_config_file_and_set_overrides(capsys, tmp_path):
    config = tmp_path / "ga.toml"
    config.write_text("[ga]\npopulation = 30\nmax_generations = 4\nmutation_rate = 0.01\n[sim]\nmonitor_cost = 5\n")
    status, out, err = cli(capsys, "evolve", "--config", str(config), "--set", "max_generations=6",
                           "--set", "sim.closeness_scale=3", "--db", str(tmp_path / "r.db"), "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["parameters"]["ga"]["population"] == 30
    assert data["parameters"]["ga"]["mutation_rate"] == 0.01
    assert data["generations"] == 6  # --set beats the file
    assert data["parameters"]["sim"]["monitor_cost"] == 5.0
    assert data["parameters"]["sim"]["closeness_scale"] == 3.0


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--population", "1"], "--population"),
        (["--set", "mutation_rate=-0.1"], "mutation_rate"),
        (["--set", "crossover_rate=2"], "crossover_rate"),
        (["--distance", "10-2"], "LO must not exceed HI"),
        (["--noise", "-1"], "--noise"),
        (["--set", "no_such_field=3"], "unknown field 'no_such_field'"),
        (["--set", "population"], "NAME=VALUE"),
        (["--stagnation", "0"], "--stagnation"),
    ],
)
def test_evolve_bad_parameters_leave_the_database_untouched(capsys, tmp_path, args, fragment):
    db = tmp_path / "r.db"
    assert cli(capsys, "evolve", "--population", "20", "--max-generations", "2", "--db", str(db))[0] == 0
    before = db.read_bytes()
    status, _, err = cli(capsys, "evolve", "--db", str(db), *args)
    assert status == 2 and fragment in err and err.count("\n") == 1
    assert db.read_bytes() == before


@pytest.mark.parametrize("content", [b"hello, I am a text file\n", b"SQLite format 3\x00" + b"\x00" * 200])
def test_evolve_refuses_foreign_database_files(capsys, tmp_path, content):
    db = tmp_path / "foreign.db"
    db.write_bytes(content)
    status, _, err = cli(capsys, "evolve", "--population", "20", "--db", str(db))
    assert status == 2 and str(db) in err and err.count("\n") == 1
    assert db.read_bytes() == content


def test_evolve_bad_config_files(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[ga\npopulation = 3\n")
    status, _, err = cli(capsys, "evolve", "--config", str(bad), "--db", str(tmp_path / "r.db"))
    assert status == 2 and "invalid TOML" in err and "line 1" in err
    bad.write_text("[ga]\npopulation = 'many'\n")
    status, _, err = cli(capsys, "evolve", "--config", str(bad), "--db", str(tmp_path / "r.db"))
    assert status == 2 and "[ga].population: expected an integer" in err
    status, _, err = cli(capsys, "evolve", "--config", str(tmp_path / "missing.toml"))
    assert status == 2 and "no such config file" in err
    assert not (tmp_path / "r.db").exists()


# ----------------------------------------------------------------------------- bounded memory


def test_huge_requests_are_refused_up_front_naming_the_limit(capsys, tmp_path):
    for args in (("simulate", "pr", "--pairs", "100000000"), ("simulate", "pr", "--pairs", "5000", "--trace"),
                 ("analyze", "pr", "--pairs", "100000000"), ("baselines", "--pairs", "100000000"),
                 ("baselines", "--test-pairs", "100000000"), ("model-select", "--test-pairs", "100000000"),
                 ("random", "--length", "100000000"), ("evolve", "--population", "100000000"),
                 ("evolve", "--set", "sim.step_budget=10000000", "--db", str(tmp_path / "r.db"))):
        status, out, err = cli(capsys, *args)
        assert status == 2 and out == "" and err.count("\n") == 1, args
        assert "at most" in err, (args, err)
    assert not (tmp_path / "r.db").exists()  # refused before anything was written
    big = tmp_path / "big.mgp"
    big.write_text("MAIN:\n" + "  NOP\n" * 300_000)
    status, _, err = cli(capsys, "show", str(big))
    assert status == 2 and "at most 1 MiB" in err


def test_simulate_gives_the_same_rows_and_mean_in_any_chunking(capsys, monkeypatch):
    from monitorgp.cli import programs

    args = ("simulate", "dpr", "--noise", "1", "--distance", "2-10", "--pairs", "23", "--seed", "4", "--json")
    whole = json.loads(cli(capsys, *args)[1])
    monkeypatch.setattr(programs, "CHUNK_PAIRS", 5)
    pieces = json.loads(cli(capsys, *args)[1])
    assert pieces == whole
    assert [t["trial"] for t in pieces["trials"]] == list(range(23))
    traced = json.loads(cli(capsys, *args, "--trace")[1])
    assert [t["fitness"] for t in traced["trials"]] == [t["fitness"] for t in whole["trials"]]
    assert traced["mean_fitness"] == whole["mean_fitness"]
