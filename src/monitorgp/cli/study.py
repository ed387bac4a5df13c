"""Study steps more than one command runs: a stored experiment's yardsticks, and its report.

``reproduce`` (experiments) runs both after the grid; ``yardsticks`` and ``report`` run one each.
"""

from __future__ import annotations

from pathlib import Path

from rich.console import Console

from .common import UserError
from .interrupts import running
from .store import workers_for


def write_study_report(store, name: str | None, out: Path) -> Path:
    """Analyse an experiment in ``store`` and write its report to ``out``; returns the HTML path."""
    from ..experiment import StoreError
    from ..report import analyse_study, write_report
    from ..studies import select_experiment

    try:
        experiment_id, design = select_experiment(store, name)
        study = analyse_study(store, experiment_id, design)
    except StoreError as exc:
        raise UserError(str(exc)) from None
    try:
        return write_report(study, out)["html"]
    except OSError as exc:
        raise UserError(f"--out: cannot write to {out} ({exc.strerror or exc})") from None


def compute_yardsticks(store, name, workers, scheduler) -> list[str]:
    from ..experiment import StoreError
    from ..studies import select_experiment
    from ..yardsticks import study

    try:
        experiment_id, design = select_experiment(store, name)
    except StoreError as exc:
        raise UserError(str(exc)) from None
    # Nothing left to compute (reproduce computes them beside the runs): no workers to start.
    executor = workers_for(workers, scheduler) if study.pending(store, experiment_id, design) else workers_for(1, None)
    console = Console(stderr=True, highlight=False)
    cells = {c.index: c for c in design.cells()}
    try:
        with running(executor):
            results = study.compute(store, experiment_id, design, executor, lambda i, y: console.print(
                f"yardsticks of {cells[i].label}: nothing {y.nothing:.1f}, best baseline "
                f"{y.best_baseline.test_fitness:.1f} ({y.best_baseline.family}), Bayes {y.bayes:.1f}, clairvoyant "
                f"{y.clairvoyant:.1f} [{y.seconds:.1f} s]", markup=False, soft_wrap=True))
    except StoreError as exc:
        raise UserError(str(exc)) from None
    return [
        f"{cells[i].label}: nothing {y.nothing:.1f}, best baseline {y.best_baseline.test_fitness:.1f} "
        f"({y.best_baseline.family}), Bayes {y.bayes:.1f} (at most {y.bounds.gap:.0f} below optimal), "
        f"clairvoyant {y.clairvoyant:.1f}"
        for i, y in sorted(results.items())
    ]
