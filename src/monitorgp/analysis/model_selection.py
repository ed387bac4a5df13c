"""Model selection by the optimum: which model's best strategies are the paper's?

A strategy can only be as good as the model lets it be. For each candidate model (simulator
parameters the paper leaves free) and each cell of the paper's grid, every baseline family is
tuned on training pairs and scored on test pairs (:mod:`monitorgp.yardsticks.optimum`); the cell's
*winner* is the family with the best training fitness (chosen as evolved programs are), and it
agrees with Table 1 by the one rule of :mod:`.paper`. The candidate whose winners agree in the
most cells becomes the default model (docs/model.md); ties go to the one closest to the paper's
text (:func:`text_distance`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..sim import SMALL_OBSTACLE, Condition, SimParams
from ..yardsticks.baselines import BESIDE_FAMILIES
from ..yardsticks.optimum import optimum_definition, optimum_task
from . import paper

#: The paper's grid (SPEC §7).
PAPER_NOISE = (0.0, 0.2, 1.0, 3.0, 5.0)
PAPER_DISTANCES = ((1.0, 4.0), (2.0, 10.0), (15.0, 18.0))
_SEED_DOMAIN = 11


@dataclass(frozen=True)
class Candidate:
    """A candidate model: changes to today's model (:data:`~monitorgp.sim.SMALL_OBSTACLE`)."""

    changes: tuple[tuple[str, float], ...]

    @property
    def params(self) -> SimParams:
        return replace(SMALL_OBSTACLE, **dict(self.changes))

    @property
    def name(self) -> str:
        return ", ".join(f"{k}={v:g}" for k, v in self.changes) or "small-obstacle"

    @classmethod
    def parse(cls, text: str) -> Candidate:
        """``"obstacle_size=5,goal_spread=0.9"`` (ValueError naming the part that is wrong)."""
        changes = []
        fields = set(SimParams.__dataclass_fields__) - {"language"}
        for item in filter(None, (part.strip() for part in text.split(","))):
            key, sep, value = item.partition("=")
            key = key.strip()
            if not sep or key not in fields:
                raise ValueError(f"expected FIELD=NUMBER with a simulator field ({', '.join(sorted(fields))}), "
                                 f"got {item!r}")
            try:
                number = float(value)
            except ValueError:
                raise ValueError(f"{key}: expected a number, got {value.strip()!r}") from None
            changes.append((key, number))
        candidate = cls(tuple(changes))
        candidate.params  # noqa: B018  (SimParams checks the values)
        return candidate


def text_distance(candidate: Candidate) -> tuple:
    """How far a candidate departs from the paper's text and SPEC's first reading, for ties.

    Fewer changed values first; then the goal nearer the middle of its face (SPEC's choice), an
    obstacle nearer 1 × 1 (small enough to pass beside, as the paper's robots did), and the
    other values nearer today's.
    """
    params = candidate.params
    others = sum(abs(getattr(params, k) - getattr(SMALL_OBSTACLE, k)) / max(abs(getattr(SMALL_OBSTACLE, k)), 1e-9)
                 for k, _ in candidate.changes if k not in ("goal_spread", "obstacle_size"))
    return (len(candidate.changes), params.goal_spread, abs(math.log(params.obstacle_size)), others)


#: The candidates of the default selection (docs/model.md): obstacle sizes × goal placements, and
#: the price of a reading (SPEC's 10 is a choice too) at the corners of that grid.
OBSTACLE_SIZES = (1.0, 2.0, 3.0, 5.0, 7.0, 10.0)
GOAL_SPREADS = (0.0, 0.5, 0.9)
MONITOR_COSTS = (5.0, 20.0)


def _geometry(size: float, spread: float) -> tuple[tuple[str, float], ...]:
    return ((("obstacle_size", size),) if size != 1.0 else ()) + ((("goal_spread", spread),) if spread != 0.0 else ())


def default_candidates() -> list[Candidate]:
    out = [Candidate(_geometry(size, spread)) for size in OBSTACLE_SIZES for spread in GOAL_SPREADS]
    for size in (OBSTACLE_SIZES[0], 5.0):
        for spread in (GOAL_SPREADS[0], GOAL_SPREADS[-1]):
            out += [Candidate(_geometry(size, spread) + (("monitor_cost", cost),)) for cost in MONITOR_COSTS]
    return out


def cell_seeds(seed: int, condition: Condition) -> tuple[int, int]:
    """(training seed, test seed) of a cell: fixed by the selection seed and the condition alone."""
    w, (lo, hi) = condition.noise, condition.distance
    entropy = [seed, _SEED_DOMAIN, *(int(round(v * 1_000_000)) for v in (w, lo, hi))]
    train, test = np.random.SeedSequence(entropy).generate_state(2)
    return int(train), int(test)


def cell_definition(candidate: Candidate, condition: Condition, seed: int, train_pairs: int,
                    test_pairs: int) -> dict[str, Any]:
    train_seed, test_seed = cell_seeds(seed, condition)
    return optimum_definition(condition, candidate.params, train_seed, train_pairs, test_seed, test_pairs)


# ----------------------------------------------------------------------------- judging one cell


@dataclass(frozen=True)
class CellWinner:
    condition: Condition
    family: str  # the tuned family with the best training fitness
    strategy_class: str
    test_fitness: float
    nothing: float
    runner_up: str | None  # the best family (by training fitness) of another class
    lead: float | None  # winner − runner-up, test fitness
    lead_standard_error: float | None  # of the paired per-trial difference
    agrees: bool | None  # None: not a cell of Table 1
    monitors_once: bool
    passes_beside: bool
    attributes: dict[str, bool] = field(default_factory=dict)  # Table 1's marks: does ours have them?
    families: dict[str, float] = field(default_factory=dict)  # test fitness of every family

    def as_dict(self) -> dict[str, Any]:
        return {
            "noise": self.condition.noise, "distance": list(self.condition.distance), "winner": self.family,
            "class": self.strategy_class, "test_fitness": round(self.test_fitness, 2), "nothing": round(self.nothing, 2),
            "runner_up": self.runner_up, "lead": None if self.lead is None else round(self.lead, 2),
            "lead_standard_error": None if self.lead_standard_error is None else round(self.lead_standard_error, 2),
            "agrees": self.agrees, "monitors_once": self.monitors_once, "passes_beside": self.passes_beside,
            "paper": paper.TABLE_1.get((self.condition.noise, self.condition.distance)),
            "attributes": self.attributes, "families": {k: round(v, 2) for k, v in self.families.items()},
        }


def judge_cell(condition: Condition, data: dict[str, Any]) -> CellWinner:
    """The winner of one cell's tuned families and how it compares with Table 1."""
    families = sorted(data["families"], key=lambda f: -f["train_fitness"])
    winner = families[0]
    winner_class = paper.baseline_class(winner["family"])
    rivals = [f for f in families if paper.baseline_class(f["family"]) != winner_class]
    runner_up = rivals[0] if rivals else None
    lead = se = None
    if runner_up is not None:
        difference = np.asarray(winner["test_trials"]) - np.asarray(runner_up["test_trials"])
        lead = float(difference.mean())
        se = float(difference.std(ddof=1) / math.sqrt(len(difference))) if len(difference) > 1 else None
    once = winner["one_reading_share"] >= paper.MONITORS_ONCE_SHARE
    beside = winner["family"] in BESIDE_FAMILIES
    attributes = {"monitors once": once} if once else {}
    if beside:
        attributes["passes beside"] = True
    return CellWinner(
        condition=condition, family=winner["family"], strategy_class=winner_class,
        test_fitness=winner["test_fitness"], nothing=data["nothing"],
        runner_up=None if runner_up is None else runner_up["family"], lead=lead, lead_standard_error=se,
        agrees=paper.agrees(winner_class, condition.noise, condition.distance),
        monitors_once=once, passes_beside=beside,
        attributes=paper.attribute_agreement(set(attributes), condition.noise, condition.distance),
        families={f["family"]: f["test_fitness"] for f in data["families"]},
    )


@dataclass(frozen=True)
class CandidateResult:
    candidate: Candidate
    cells: list[CellWinner]

    @property
    def agreement(self) -> int:
        return sum(bool(c.agrees) for c in self.cells)

    @property
    def judged(self) -> int:
        return sum(c.agrees is not None for c in self.cells)

    @property
    def attribute_agreement(self) -> tuple[int, int]:
        """(marks of Table 1 ours shares, marks in all) over the cells whose class agrees."""
        marks = [ok for c in self.cells if c.agrees for ok in c.attributes.values()]
        return sum(marks), len(marks)

    def as_dict(self) -> dict[str, Any]:
        shared, marks = self.attribute_agreement
        return {"candidate": self.candidate.name, "changes": dict(self.candidate.changes),
                "agreement": self.agreement, "cells_judged": self.judged,
                "marks_shared": shared, "marks": marks, "cells": [c.as_dict() for c in self.cells]}


def choose(results: Sequence[CandidateResult]) -> CandidateResult:
    """The candidate with the most agreement; ties to the one closest to the paper's text."""
    return min(results, key=lambda r: (-r.agreement, text_distance(r.candidate)))


# ----------------------------------------------------------------------------- running it


@dataclass(frozen=True)
class Selection:
    results: list[CandidateResult]
    seed: int
    train_pairs: int
    test_pairs: int
    computed: int  # cells tuned now (the rest came from the store)
    seconds: float

    @property
    def chosen(self) -> CandidateResult:
        return choose(self.results)

    def as_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "train_pairs": self.train_pairs, "test_pairs": self.test_pairs,
                "chosen": self.chosen.candidate.name, "candidates": [r.as_dict() for r in self.results]}


def select(store, executor, candidates: Sequence[Candidate], seed: int = 1993, train_pairs: int = 150,
           test_pairs: int = 300, noise_levels: Sequence[float] = PAPER_NOISE,
           distances: Sequence[tuple[float, float]] = PAPER_DISTANCES,
           on_cell: Callable[[int, int], None] | None = None) -> Selection:
    """Tune (or read from ``store``) every candidate × cell, then judge them; resumable at any point."""
    import time

    started = time.perf_counter()
    conditions = [Condition(w, d) for d in distances for w in noise_levels]
    definitions = {(i, j): cell_definition(c, cond, seed, train_pairs, test_pairs)
                   for i, c in enumerate(candidates) for j, cond in enumerate(conditions)}
    data: dict[tuple[int, int], dict[str, Any]] = {}
    pending = {}
    for key, definition in definitions.items():
        stored = store.optimum(definition)
        if stored is not None:
            data[key] = stored
        else:
            pending[key] = definition
    # Longest first (long ranges, many candidates to tune) so no worker idles at the end.
    order = sorted(pending, key=lambda k: -conditions[k[1]].distance[1])
    futures = {executor.submit(optimum_task, pending[k]): k for k in order}
    total = len(definitions)
    if on_cell is not None:
        on_cell(len(data), total)
    while futures:
        for future in executor.wait_first(list(futures)):
            key = futures.pop(future)
            result = future.result()
            store.save_optimum(definitions[key], result)
            data[key] = result
            if on_cell is not None:
                on_cell(len(data), total)
    results = [CandidateResult(c, [judge_cell(cond, data[(i, j)]) for j, cond in enumerate(conditions)])
               for i, c in enumerate(candidates)]
    return Selection(results, seed, train_pairs, test_pairs, len(pending), time.perf_counter() - started)


# ----------------------------------------------------------------------------- reporting


def _cell_text(c: CellWinner) -> str:
    mark = "✓" if c.agrees else "✗" if c.agrees is not None else ""
    lead = "" if c.lead is None else f" +{c.lead:.0f}" if c.lead >= 0 else f" {c.lead:.0f}"
    return f"{mark} {c.family}{lead}"


def markdown(selection: Selection) -> str:
    """The evidence as Markdown: agreement per candidate, then each candidate's cells."""
    chosen = selection.chosen
    lines = [
        "# Model selection by the optimum", "",
        f"Every baseline family tuned on {selection.train_pairs} training pairs and scored on "
        f"{selection.test_pairs} test pairs per cell (seed {selection.seed}); a cell's winner is the family with "
        "the best training fitness; ✓ = its class (proportional / check / no monitoring / periodic) is that of "
        "Table 1's entry (monitorgp.analysis.paper). The number after the family is its lead in test fitness "
        "over the best family of another class.", "",
        f"**Chosen: {chosen.candidate.name}** — {chosen.agreement} of {chosen.judged} cells agree.", "",
        "| candidate | agree | Table 1 marks shared |", "|---|---|---|",
    ]
    for r in sorted(selection.results, key=lambda r: (-r.agreement, text_distance(r.candidate))):
        shared, marks = r.attribute_agreement
        lines.append(f"| {r.candidate.name} | {r.agreement} / {r.judged} | {shared} / {marks} |")
    for r in selection.results:
        lines += ["", f"## {r.candidate.name}: {r.agreement} of {r.judged}", ""]
        noise = sorted({c.condition.noise for c in r.cells})
        lines += ["| range | " + " | ".join(f"w = {w:g}" for w in noise) + " |",
                  "|---|" + "---|" * len(noise)]
        for distance in sorted({c.condition.distance for c in r.cells}):
            row = {c.condition.noise: c for c in r.cells if c.condition.distance == distance}
            lines.append(f"| {distance[0]:g}–{distance[1]:g} | " + " | ".join(_cell_text(row[w]) for w in noise) + " |")
    return "\n".join(lines) + "\n"
