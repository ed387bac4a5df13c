"""What Atkin & Cohen (1993) reported, to set beside our results (docs/spec.md §8; OCR-uncertain cells),
and the one rule by which a strategy of ours *agrees* with a cell of their Table 1.

The rule, used by the report, the replication and model selection alike:

* every strategy falls in one **class**: *proportional* (PR, DPR, PR², blind-then-PR,
  beside-then-PR and check-then-PR: the last moves are scaled by a range reading), *check* (only whether the obstacle is seen
  decides), *no monitoring* (no range reading: doing nothing, a blind approach, passing beside),
  or *periodic* (fixed moves between readings, which never won a cell of the paper);
* a Table 1 cell's class is that of the strategy it names (its "passes beside" and "monitors once"
  marks are attributes, not classes);
* ours **agrees** with a cell when the classes are equal. "Monitors once" and "passes beside" are
  judged separately and reported beside the class agreement, never folded into it: a strategy
  *monitors once* when at least 80% of its test trials take exactly one range reading (the
  strategy reader's majority rule), and *passes beside* when the strategy reader says so (for a
  tuned baseline: the families that step aside of the obstacle, ``BESIDE_FAMILIES``).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

#: Table 1: the best program's strategy per (w, distance range).
TABLE_1: dict[tuple[float, tuple[float, float]], str] = {
    (0.0, (1.0, 4.0)): "PR² (monitors once)",
    (0.2, (1.0, 4.0)): "PR(c≈.4)",
    (1.0, (1.0, 4.0)): "PR², passes beside, monitors once",
    (3.0, (1.0, 4.0)): "check, passes beside, monitors once",
    (5.0, (1.0, 4.0)): "PR(c≈.2), monitors once",
    (0.0, (2.0, 10.0)): "PR²",
    (0.2, (2.0, 10.0)): "DPR",
    (1.0, (2.0, 10.0)): "PR(c)",
    (3.0, (2.0, 10.0)): "no monitoring, passes beside",
    (5.0, (2.0, 10.0)): "no monitoring, passes beside",
    (0.0, (15.0, 18.0)): "DPR",
    (0.2, (15.0, 18.0)): "PR(c≈.4)",
    (1.0, (15.0, 18.0)): "DPR, passes beside, monitors once",
    (3.0, (15.0, 18.0)): "DPR",
    (5.0, (15.0, 18.0)): "DPR",
}

#: Families named in each Table 1 entry (for "same family" comparisons).
TABLE_1_FAMILIES: dict[tuple[float, tuple[float, float]], set[str]] = {
    key: {
        family
        for family, marker in (("PR²", "PR²"), ("DPR", "DPR"), ("PR", "PR("), ("check", "check"),
                               ("passes beside", "passes beside"), ("monitors once", "monitors once"),
                               ("no monitoring", "no monitoring"), ("periodic", "periodic"))
        if marker in text
    }
    for key, text in TABLE_1.items()
}

ANOVA = "both main effects p < .0001, no interaction"
FITNESS = "best programs about 1205–1288 in a typical cell, about 1000 for doing nothing"

# ----------------------------------------------------------------------------- the agreement rule

PROPORTIONAL = "proportional"
CHECK = "check"
NO_MONITORING = "no monitoring"
PERIODIC = "periodic"
CLASSES = (PROPORTIONAL, CHECK, NO_MONITORING, PERIODIC)

#: The class of each tuned baseline family (monitorgp.yardsticks.baselines.FAMILIES).
BASELINE_CLASSES: dict[str, str] = {
    "PR": PROPORTIONAL,
    "DPR": PROPORTIONAL,
    "PR²": PROPORTIONAL,
    "blind-then-PR": PROPORTIONAL,
    "looped-blind-then-PR": PROPORTIONAL,
    "beside-then-PR": PROPORTIONAL,
    "check-then-PR": PROPORTIONAL,  # sight ends the approach, a reading sets the last moves (the reader: PR)
    "check": CHECK,
    "periodic": PERIODIC,
    "blind": NO_MONITORING,
    "pass-beside": NO_MONITORING,
    "nothing": NO_MONITORING,
}
#: Share of test trials with exactly one reading for "monitors once" (the strategy reader's rule).
MONITORS_ONCE_SHARE = 0.8


def _key(noise: float, distance: tuple[float, float]) -> tuple[float, tuple[float, float]]:
    return float(noise), (float(distance[0]), float(distance[1]))


def in_table_1(noise: float, distance: tuple[float, float]) -> bool:
    return _key(noise, distance) in TABLE_1


def paper_class(noise: float, distance: tuple[float, float]) -> str | None:
    """The class of the paper's Table 1 strategy for this cell (None: not a cell of the paper)."""
    families = TABLE_1_FAMILIES.get(_key(noise, distance))
    return None if families is None else reader_class(families)


def paper_attributes(noise: float, distance: tuple[float, float]) -> set[str]:
    """The marks of the cell's entry: a subset of {"monitors once", "passes beside"}."""
    return TABLE_1_FAMILIES.get(_key(noise, distance), set()) & {"monitors once", "passes beside"}


def baseline_class(family: str) -> str:
    try:
        return BASELINE_CLASSES[family]
    except KeyError:
        raise ValueError(f"unknown baseline family {family!r} (known: {', '.join(BASELINE_CLASSES)})") from None


def reader_class(families: Iterable[str]) -> str | None:
    """The class of a strategy-reader result (its label families); None when it names no strategy."""
    named = set(families)
    if named & {"PR", "DPR", "PR²"}:
        return PROPORTIONAL
    if "check" in named:
        return CHECK
    if "no monitoring" in named:
        return NO_MONITORING
    if "periodic" in named:
        return PERIODIC
    return None


def monitors_once(readings_per_trial) -> bool:
    """At least 80% of the trials take exactly one range reading."""
    counts = np.asarray(readings_per_trial, dtype=np.float64)
    return bool(counts.size and np.mean(counts == 1) >= MONITORS_ONCE_SHARE)


def agrees(ours: str | None, noise: float, distance: tuple[float, float]) -> bool | None:
    """Whether a strategy of class ``ours`` agrees with Table 1 here (None: not a cell of the paper)."""
    theirs = paper_class(noise, distance)
    if theirs is None:
        return None
    return ours == theirs


def attribute_agreement(attributes: set[str], noise: float, distance: tuple[float, float]) -> dict[str, bool]:
    """For each mark of the cell's entry ("monitors once", "passes beside"): whether ours has it too."""
    return {mark: mark in attributes for mark in sorted(paper_attributes(noise, distance))}
