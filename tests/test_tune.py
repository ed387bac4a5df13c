"""benchmarks/tune.py: an Optuna search over GA settings, stored in SQLite, deterministic, resumable."""

from __future__ import annotations

import sqlite3
import sys
from pathlib import Path

import pytest

optuna = pytest.importorskip("optuna")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import tune  # noqa: E402

# A tiny GA on one cell: each trial is a few seconds, and what is tested is the search around it.
TINY = ["--seeds", "2", "--noise", "0.5", "--distances", "3-7", "--fix", "population=40",
        "--fix", "max_generations=4", "--fix", "final_selection_pairs=20", "--startup", "1", "--workers", "1"]


def search(tmp_path: Path, trials: int, seed: int = 3, name: str = "s") -> dict:
    return tune.main(["--study", "t", "--trials", str(trials), "--seed", str(seed), "--db", str(tmp_path / f"{name}.db"),
                      "--optuna", str(tmp_path / f"{name}-optuna.db"), *TINY])


def params_in_order(result: dict) -> list[dict]:
    return [row["params"] for row in sorted(result["trials"], key=lambda row: row["trial"])]


def stored_runs(path: Path) -> int:
    with sqlite3.connect(path) as db:
        return db.execute("select count(*) from runs").fetchone()[0]


def test_a_search_is_stored_and_resumes_where_it_stopped(tmp_path):
    first = search(tmp_path, 2)
    assert len(first["trials"]) == 2 and {row["state"] for row in first["trials"]} <= {"complete", "pruned"}
    for row in first["trials"]:
        assert set(row["params"]) == set(tune.SPACE)
        assert all(row["params"][k] in tune.SPACE[k] for k in tune.SPACE)
    runs = stored_runs(tmp_path / "s.db")
    assert runs >= 2  # a trial's replicates are runs of the monitorgp store
    again = search(tmp_path, 2)  # nothing left to do: no new trial, no new run
    assert params_in_order(again) == params_in_order(first) and stored_runs(tmp_path / "s.db") == runs
    more = search(tmp_path, 3)
    assert params_in_order(more)[:2] == params_in_order(first) and len(more["trials"]) == 3
    # The same seed from nothing proposes the same settings, however the search was split.
    straight = search(tmp_path, 3, name="straight")
    assert params_in_order(straight) == params_in_order(more)
    other = search(tmp_path, 3, seed=4, name="other")
    assert params_in_order(other) != params_in_order(more)


def test_a_trial_a_kill_left_running_is_run_again_with_its_setting(tmp_path):
    search(tmp_path, 1)
    storage = optuna.storages.RDBStorage(f"sqlite:///{tmp_path / 's-optuna.db'}")
    study = optuna.load_study(study_name="t", storage=storage)
    left = study.ask({key: optuna.distributions.CategoricalDistribution(values) for key, values in tune.SPACE.items()})
    killed = dict(left.params)
    result = search(tmp_path, 2)
    states = {t.number: t.state for t in optuna.load_study(study_name="t", storage=storage).trials}
    assert states[left.number] == optuna.trial.TrialState.FAIL
    rerun = [row for row in result["trials"] if row["trial"] > left.number]
    assert len(rerun) == 1 and rerun[0]["params"] == killed


def test_clipped_share_bounds_each_run(tmp_path):
    class Margin:
        def __init__(self, shares):
            self.shares = shares

    assert tune.clipped_mean_share([Margin([3.0, 0.5]), Margin([-7.0, 0.0])]) == pytest.approx((1 + 0.5 - 1 + 0) / 4)
