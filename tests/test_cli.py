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
        assert trial["monitors"] == 1 and trial["monitor_cost"] == 10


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
    assert status == 2 and "cannot read" in err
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
