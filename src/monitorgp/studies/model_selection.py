"""Model selection by the optimum: which model's best strategies are the paper's?

A strategy can only be as good as the model lets it be. For each candidate model (simulator
parameters the paper leaves free) and each cell of the paper's grid, every baseline family is
tuned on training pairs and scored on test pairs (:mod:`monitorgp.yardsticks.optimum`); the cell's
*winner* is the family best on as many choosing pairs of its own (each family's program tuned on
the training pairs: on training fitness a large grid would win by its size), and it agrees with
Table 1 by the one rule of :mod:`.paper`. The candidate whose winners agree in the
most cells becomes the default model (docs/model.md); ties go to the one closest to the paper's
text (:func:`text_distance`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..config import ConfigError, build, parse_scalar
from ..sim import SMALL_OBSTACLE, Condition, SimParams
from ..yardsticks import (
    BESIDE_FAMILIES,
    ONE_DIMENSIONAL_FAMILIES,
    bayes_definition,
    bayes_task,
    optimum_definition,
    optimum_task,
)
from . import paper

#: The paper's grid (docs/spec.md §7).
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
        """``"obstacle_size=5,goal_spread=0.9"`` (ConfigError naming the part that is wrong)."""
        values: dict[str, Any] = {}
        for item in filter(None, (part.strip() for part in text.split(","))):
            key, sep, value = item.partition("=")
            if not sep or not key.strip():
                raise ConfigError(f"expected FIELD=VALUE, got {item!r}")
            values[key.strip()] = parse_scalar(value)
        if "language" in values:
            raise ConfigError("the language is not a model value")
        params = build(SimParams, values, "--candidate", SMALL_OBSTACLE)  # checks names, types, ranges
        return cls(tuple((key, getattr(params, key)) for key in values))


def text_distance(candidate: Candidate) -> tuple:
    """How far a candidate departs from the paper's text and the first reading of the model (docs/spec.md), for ties.

    Fewer changed values first; then the goal nearer the middle of its face (docs/spec.md's choice), an
    obstacle nearer 1 × 1 (small enough to pass beside, as the paper's robots did), and the
    other values nearer today's.
    """
    params = candidate.params
    others = sum(abs(getattr(params, k) - getattr(SMALL_OBSTACLE, k)) / max(abs(getattr(SMALL_OBSTACLE, k)), 1e-9)
                 for k, _ in candidate.changes if k not in ("goal_spread", "obstacle_size"))
    return (len(candidate.changes), params.goal_spread, abs(math.log(params.obstacle_size)), others)


#: The candidates of the default selection (docs/model.md): obstacle sizes × goal placements; then
#: the price of a reading (docs/spec.md's 10 is a choice too) halved and doubled, for today's model and for
#: the geometries where the first stage agreed most (obstacles of 5 and more, goals off the middle).
OBSTACLE_SIZES = (1.0, 2.0, 3.0, 5.0, 7.0, 10.0)
GOAL_SPREADS = (0.0, 0.5, 0.9)
MONITOR_COSTS = (5.0, 20.0)
MONITOR_COST_GEOMETRIES = ((1.0, 0.0), (5.0, 0.5), (5.0, 0.9), (7.0, 0.5), (7.0, 0.9), (10.0, 0.5), (10.0, 0.9))


def _geometry(size: float, spread: float) -> tuple[tuple[str, float], ...]:
    return ((("obstacle_size", size),) if size != 1.0 else ()) + ((("goal_spread", spread),) if spread != 0.0 else ())


def default_candidates() -> list[Candidate]:
    out = [Candidate(_geometry(size, spread)) for size in OBSTACLE_SIZES for spread in GOAL_SPREADS]
    for size, spread in MONITOR_COST_GEOMETRIES:
        out += [Candidate(_geometry(size, spread) + (("monitor_cost", cost),)) for cost in MONITOR_COSTS]
    return out


def cell_seeds(seed: int, condition: Condition, replicate: int = 0) -> tuple[int, int]:
    """(training seed, test seed) of a cell: fixed by the selection seed, the condition and the replicate."""
    w, (lo, hi) = condition.noise, condition.distance
    entropy = [seed, _SEED_DOMAIN, *(int(round(v * 1_000_000)) for v in (w, lo, hi))] + ([replicate] if replicate else [])
    train, test = np.random.SeedSequence(entropy).generate_state(2)
    return int(train), int(test)


def cell_definition(candidate: Candidate, condition: Condition, seed: int, train_pairs: int,
                    test_pairs: int, replicate: int = 0) -> dict[str, Any]:
    train_seed, test_seed = cell_seeds(seed, condition, replicate)
    return optimum_definition(condition, candidate.params, train_seed, train_pairs, test_seed, test_pairs)


# ----------------------------------------------------------------------------- judging one cell


@dataclass(frozen=True)
class CellWinner:
    condition: Condition
    family: str  # the tuned family best on the choosing pairs
    strategy_class: str
    test_fitness: float
    nothing: float
    runner_up: str | None  # the best family (by training fitness) of another class
    lead: float | None  # winner − runner-up, test fitness
    choice_lead: float | None  # winner − runner-up on the pairs the choice was made on (the margin of the choice)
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
            "choice_lead": None if self.choice_lead is None else round(self.choice_lead, 2),
            "lead_standard_error": None if self.lead_standard_error is None else round(self.lead_standard_error, 2),
            "agrees": self.agrees, "monitors_once": self.monitors_once, "passes_beside": self.passes_beside,
            "paper": paper.TABLE_1.get((self.condition.noise, self.condition.distance)),
            "attributes": self.attributes, "families": {k: round(v, 2) for k, v in self.families.items()},
        }


def _selection_fitness(family: dict[str, Any]) -> float:
    """What the families are compared by: fitness on the choosing pairs (optima stored before
    they were drawn: on the training pairs)."""
    choice = family.get("choice_fitness")
    return family["train_fitness"] if choice is None else choice


def judge_cell(condition: Condition, data: dict[str, Any]) -> CellWinner:
    """The winner of one cell's tuned families and how it compares with Table 1."""
    families = sorted(data["families"], key=lambda f: -_selection_fitness(f))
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
        runner_up=None if runner_up is None else runner_up["family"], lead=lead,
        choice_lead=None if runner_up is None else _selection_fitness(winner) - _selection_fitness(runner_up),
        lead_standard_error=se,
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


def choose(results: Sequence[CandidateResult], agreement: Callable[[CandidateResult], float] | None = None
           ) -> CandidateResult:
    """The candidate with the most agreement; ties to the one closest to the paper's text."""
    score = agreement or (lambda r: r.agreement)
    return min(results, key=lambda r: (-score(r), text_distance(r.candidate)))


# ----------------------------------------------------------------------------- running it


@dataclass(frozen=True)
class Selection:
    """Every candidate judged on the first replicate of pairs; contenders on every replicate.

    A count of 15 cells moves by one when a single near-tie flips, so after the first replicate the
    candidates within ``race_margin`` of the best are judged again on independent pairs and ranked by
    their mean agreement over the replicates.
    """

    results: list[CandidateResult]  # replicate 0, every candidate
    replicates: dict[Candidate, list[CandidateResult]]  # every replicate each candidate was judged on
    seed: int
    train_pairs: int
    test_pairs: int
    computed: int  # cells tuned now (the rest came from the store)
    seconds: float
    cells: int = 0  # cells judged, over every replicate: the computed ones and those read from the store

    def mean_agreement(self, result: CandidateResult) -> float:
        runs = self.replicates.get(result.candidate, [result])
        return sum(r.agreement for r in runs) / len(runs)

    @property
    def contenders(self) -> list[CandidateResult]:
        return [r for r in self.results if len(self.replicates.get(r.candidate, [])) > 1]

    @property
    def chosen(self) -> CandidateResult:
        return choose(self.results, self.mean_agreement)

    def as_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "train_pairs": self.train_pairs, "test_pairs": self.test_pairs,
                "chosen": self.chosen.candidate.name,
                "candidates": [r.as_dict() | {"replicate_agreement": [x.agreement for x in self.replicates[r.candidate]],
                                              "mean_agreement": self.mean_agreement(r)} for r in self.results],
                "replicates": {c.name: [r.as_dict() for r in runs[1:]] for c, runs in self.replicates.items()
                               if len(runs) > 1}}


def select(store, executor, candidates: Sequence[Candidate], seed: int = 1993, train_pairs: int = 150,
           test_pairs: int = 300, noise_levels: Sequence[float] = PAPER_NOISE,
           distances: Sequence[tuple[float, float]] = PAPER_DISTANCES,
           on_cell: Callable[[int, int], None] | None = None, replicates: int = 2,
           race_margin: int = 1) -> Selection:
    """Tune (or read from ``store``) every candidate × cell, then judge them; resumable at any point.

    Replicates after the first are run only for the candidates within ``race_margin`` cells of the
    best count of the first (the contenders).
    """
    import time

    started = time.perf_counter()
    conditions = [Condition(w, d) for d in distances for w in noise_levels]
    computed = cells = 0
    judged: dict[Candidate, list[CandidateResult]] = {c: [] for c in candidates}
    field_ = list(candidates)
    for replicate in range(max(1, replicates)):
        definitions = {(i, j): cell_definition(c, cond, seed, train_pairs, test_pairs, replicate)
                       for i, c in enumerate(field_) for j, cond in enumerate(conditions)}
        total = len(definitions)
        stored = sum(store.optimum(d) is not None for d in definitions.values())
        done = [stored]
        if on_cell is not None:
            on_cell(stored, total)

        def tick(done=done, total=total) -> None:
            done[0] += 1
            if on_cell is not None:
                on_cell(done[0], total)

        # Longest first (long ranges have the longest programs to tune) so no worker idles at the end.
        order = sorted(definitions, key=lambda k: -conditions[k[1]].distance[1])
        data = _run_cached(store, executor, optimum_task, {k: definitions[k] for k in order}, tick)
        computed += total - stored
        cells += total
        for i, c in enumerate(field_):
            judged[c].append(CandidateResult(c, [judge_cell(cond, data[(i, j)]) for j, cond in enumerate(conditions)]))
        if replicate == 0:
            best = max(judged[c][0].agreement for c in field_)
            field_ = [c for c in field_ if judged[c][0].agreement >= best - race_margin]
    results = [judged[c][0] for c in candidates]
    return Selection(results, judged, seed, train_pairs, test_pairs, computed, time.perf_counter() - started, cells)


def _run_cached(store, executor, task, definitions: dict, on_done: Callable[[], None] | None = None) -> dict:
    """``task(definition)`` for every definition not yet in ``store``; all results, by key."""
    data = {}
    futures = {}
    for key, definition in definitions.items():
        stored = store.optimum(definition)
        if stored is not None:
            data[key] = stored
        else:
            futures[executor.submit(task, definition)] = key
    while futures:
        for future in executor.wait_first(list(futures)):
            key = futures.pop(future)
            data[key] = future.result()
            store.save_optimum(definitions[key], data[key])
            if on_done is not None:
                on_done()
    return data


@dataclass(frozen=True)
class BayesComparison:
    """The Bayes policy of the one-dimensional task beside every tuned family, on the same test pairs."""

    condition: Condition
    bayes: float
    beaten_by: list[tuple[str, float, float]]  # (family, lead over Bayes, its standard error), test pairs
    best_one_dimensional: tuple[str, float]  # the best 1-D family on test, and its shortfall from Bayes

    def as_dict(self) -> dict[str, Any]:
        return {"noise": self.condition.noise, "distance": list(self.condition.distance),
                "bayes": round(self.bayes, 2),
                "beaten_by": [{"family": f, "lead": round(lead, 2), "standard_error": round(se, 2)}
                              for f, lead, se in self.beaten_by],
                "best_one_dimensional": {"family": self.best_one_dimensional[0],
                                         "below_bayes": round(self.best_one_dimensional[1], 2)}}


def compare_with_bayes(store, executor, candidate: Candidate, seed: int = 1993, train_pairs: int = 150,
                       test_pairs: int = 300, noise_levels: Sequence[float] = PAPER_NOISE,
                       distances: Sequence[tuple[float, float]] = PAPER_DISTANCES) -> list[BayesComparison]:
    """Where a family beats the Bayes policy of the one-dimensional task under ``candidate``, and by how much.

    A family beats it when its mean lead on the test pairs exceeds two standard errors of the
    paired per-trial difference. Uses (and fills) the same store as :func:`select`.
    """
    conditions = [Condition(w, d) for d in distances for w in noise_levels]
    optima = {i: cell_definition(candidate, c, seed, train_pairs, test_pairs) for i, c in enumerate(conditions)}
    tuned = _run_cached(store, executor, optimum_task, optima)
    bayes = _run_cached(store, executor, bayes_task, {i: bayes_definition(d) for i, d in optima.items()})
    out = []
    for i, condition in enumerate(conditions):
        policy = np.asarray(bayes[i]["bayes_trials"])
        beaten_by = []
        best_1d = ("", -math.inf)
        for family in tuned[i]["families"]:
            difference = np.asarray(family["test_trials"]) - policy
            lead, se = float(difference.mean()), float(difference.std(ddof=1) / math.sqrt(len(difference)))
            if lead > 2 * se:
                beaten_by.append((family["family"], lead, se))
            if family["family"] in ONE_DIMENSIONAL_FAMILIES and lead > best_1d[1]:
                best_1d = (family["family"], lead)
        out.append(BayesComparison(condition, float(bayes[i]["bayes"]), sorted(beaten_by, key=lambda b: -b[1]),
                                   (best_1d[0], -best_1d[1])))
    return out


def bayes_markdown(candidate: Candidate, comparisons: Sequence[BayesComparison]) -> str:
    lines = [f"## The Bayes policy under {candidate.name}", "",
             "The Bayes policy of the one-dimensional task (read straight ahead, move on the normal, stop) on the same "
             "test pairs as the families; a family *beats* it when its mean lead exceeds two standard errors of the "
             "paired difference.", "",
             "| cell | Bayes | families that beat it (lead ± s.e.) | best one-dimensional family, below Bayes by |",
             "|---|---|---|---|"]
    for c in comparisons:
        beaten = ", ".join(f"{f} +{lead:.0f} ± {se:.0f}" for f, lead, se in c.beaten_by) or "none"
        lines.append(f"| {c.condition.label()} | {c.bayes:.0f} | {beaten} | {c.best_one_dimensional[0]} "
                     f"{c.best_one_dimensional[1]:.0f} |")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- reporting


def _cell_text(c: CellWinner) -> str:
    mark = "✓" if c.agrees else "✗" if c.agrees is not None else ""
    if c.lead is None:
        return f"{mark} {c.family}"
    return f"{mark} {c.family} {c.lead:+.0f}±{c.lead_standard_error or 0:.0f}"


def _cells_table(r: CandidateResult) -> list[str]:
    noise = sorted({c.condition.noise for c in r.cells})
    lines = ["| range | " + " | ".join(f"w = {w:g}" for w in noise) + " |", "|---|" + "---|" * len(noise)]
    for distance in sorted({c.condition.distance for c in r.cells}):
        row = {c.condition.noise: c for c in r.cells if c.condition.distance == distance}
        lines.append(f"| {distance[0]:g}–{distance[1]:g} | " + " | ".join(_cell_text(row[w]) for w in noise) + " |")
    return lines


def markdown(selection: Selection) -> str:
    """The evidence as Markdown: agreement per candidate, then each candidate's cells."""
    chosen = selection.chosen
    lines = [
        "# Model selection by the optimum", "",
        f"Every baseline family tuned on {selection.train_pairs} training pairs and scored on "
        f"{selection.test_pairs} test pairs per cell (seed {selection.seed}); a cell's winner is the family best "
        f"on {selection.train_pairs} choosing pairs of its own (optima stored without them: by training fitness); ✓ = "
        "its class (proportional / check / no monitoring / periodic) is that of "
        "Table 1's entry (monitorgp.studies.paper). After the family: its lead in test fitness over the best "
        "family (on the same pairs) of another class, ± the standard error of the paired difference. Candidates within "
        "one cell of the best count are judged again on independent pairs (replicates) and ranked by their mean.", "",
        f"**Chosen: {chosen.candidate.name}** — {selection.mean_agreement(chosen):g} of {chosen.judged} cells agree "
        "(mean over its replicates).", "",
        "| candidate | agree (replicate 1) | every replicate | mean | Table 1 marks shared (replicate 1) |",
        "|---|---|---|---|---|",
    ]
    for r in sorted(selection.results, key=lambda r: (-selection.mean_agreement(r), text_distance(r.candidate))):
        shared, marks = r.attribute_agreement
        runs = selection.replicates.get(r.candidate, [r])
        lines.append(f"| {r.candidate.name} | {r.agreement} / {r.judged} | {', '.join(str(x.agreement) for x in runs)} "
                     f"| {selection.mean_agreement(r):g} | {shared} / {marks} |")
    for r in selection.results:
        runs = selection.replicates.get(r.candidate, [r])
        for number, run in enumerate(runs, 1):
            lines += ["", f"## {r.candidate.name}, replicate {number}: {run.agreement} of {run.judged}", ""]
            lines += _cells_table(run)
    return "\n".join(lines) + "\n"
