"""docs/own-condition.ipynb runs: every code cell, in order, in one namespace, in an empty
directory (the cells' own outputs are not stored, so what they print is what they compute)."""

from __future__ import annotations

import json
import os
from pathlib import Path

NOTEBOOK = Path(__file__).resolve().parent.parent / "docs" / "own-condition.ipynb"


def test_the_own_condition_notebook_runs_from_start_to_end(tmp_path, capsys):
    notebook = json.loads(NOTEBOOK.read_text(encoding="utf-8"))
    code = ["".join(cell["source"]) for cell in notebook["cells"] if cell["cell_type"] == "code"]
    assert len(code) >= 5
    assert all(not cell.get("outputs") for cell in notebook["cells"] if cell["cell_type"] == "code")
    namespace: dict = {"__name__": "__notebook__"}
    here = Path.cwd()
    os.chdir(tmp_path)
    try:
        for number, source in enumerate(code):
            exec(compile(source, f"{NOTEBOOK.name}, code cell {number}", "exec"), namespace)
    finally:
        os.chdir(here)
    printed = capsys.readouterr().out
    assert (tmp_path / "cheap-readings.toml").is_file() and (tmp_path / "study.db").is_file()
    assert (tmp_path / "report" / "report.html").is_file()
    assert "w=0.5, d=3-8" in printed and "best known" in printed
    judged = namespace["judged"]
    assert len(judged) == 2 and all(c.margin > 0 for c in judged)
    # the model change took: readings cost 10 in every stored run
    experiment = namespace["experiment"]
    assert experiment.sim.monitor_cost == 10
