"""The help speaks for the code: every command names its documentation page, the presets are
listed as they are shipped, and the figures a help text quotes are the code's own."""

from __future__ import annotations

import re
from pathlib import Path

from typer.testing import CliRunner

from monitorgp.cli import app
from monitorgp.experiment import load_preset, preset_names

ROOT = Path(__file__).resolve().parent.parent
runner = CliRunner()


def _commands() -> list[str]:
    import typer.main

    return sorted(typer.main.get_command(app).commands)


def test_every_command_names_a_documentation_page_that_exists():
    for name in _commands():
        result = runner.invoke(app, [name, "--help"], terminal_width=200)
        assert result.exit_code == 0, name
        pages = re.findall(r"Docs: (docs/[\w./-]+\.md)", result.output)
        assert pages, f"monitorgp {name} --help names no page of docs/"
        for page in pages:
            assert (ROOT / page).is_file(), f"monitorgp {name} --help names {page}, which does not exist"


def test_presets_lists_every_preset_with_its_runs_and_description():
    result = runner.invoke(app, ["presets"], terminal_width=200)
    assert result.exit_code == 0
    lines = result.output.strip().splitlines()
    assert len(lines) == len(preset_names()) >= 4
    for line, name in zip(lines, preset_names(), strict=True):
        design = load_preset(name)
        assert line.split()[0] == name
        assert f"{len(design.runs())} runs" in line and design.description in line
    # and the experiment command points to it rather than naming a few
    help_text = runner.invoke(app, ["experiment", "--help"], terminal_width=200).output
    assert "monitorgp presets" in help_text


def test_model_select_help_describes_the_default_candidates():
    from monitorgp.cli.models import DEFAULT_CANDIDATES_TEXT
    from monitorgp.studies import model_selection as ms

    candidates = ms.default_candidates()
    assert DEFAULT_CANDIDATES_TEXT.startswith(f"{len(candidates)} candidates")
    sizes = sorted({dict(c.changes).get("obstacle_size", 1.0) for c in candidates})
    spreads = sorted({dict(c.changes).get("goal_spread", 0.0) for c in candidates})
    costs = sorted({dict(c.changes)["monitor_cost"] for c in candidates if "monitor_cost" in dict(c.changes)})
    assert f"obstacle sizes {', '.join(f'{s:g}' for s in sizes)}" in DEFAULT_CANDIDATES_TEXT
    assert f"goal spreads {', '.join(f'{s:g}' for s in spreads)}" in DEFAULT_CANDIDATES_TEXT
    assert f"monitoring costs {' and '.join(f'{c:g}' for c in costs)}" in DEFAULT_CANDIDATES_TEXT
    with_costs = {(dict(c.changes).get("obstacle_size", 1.0), dict(c.changes).get("goal_spread", 0.0))
                  for c in candidates if "monitor_cost" in dict(c.changes)}
    assert with_costs == {(1.0, 0.0)} | {(s, g) for s in (5.0, 7.0, 10.0) for g in (0.5, 0.9)}
