"""The strategy reader: which monitoring strategy a program uses, read from what it does.

The program is traced on a set of trials. For each range reading z (``MONITOR EVA 3``) we record
the heading relative to the goal, the distance moved before the next reading (or the end), and
whether a hit or a STOP followed. Then:

* **no monitoring** — most trials take no range reading; **monitors once** — most take exactly one;
* the *movement law* between a reading taken facing the goal (or 45° aside of it, where most are)
  and the next reading is fitted as
  m = c·⌊z⌋ (**PR(c)**), m = b + c·⌊z⌋ with b ≥ one step (**DPR(c, b)**), m = c·⌊z⌋²
  (**PR²**), or m = a constant (**periodic**, when there are several readings per trial and no move
  is scaled by a reading). ⌊z⌋ because ``LOOP EVA 3 TIMES`` repeats ⌊z⌋ times;
* **check** — many readings see nothing (the sensor range) and trials end with a STOP right after
  the first reading that sees the obstacle: the decision uses only *whether* it is seen;
* **passes beside** — most of the progress towards the goal's face is made to the side of the
  obstacle (the robot aims beside the goal).

Each label has a confidence: the share of readings (movement laws) or trials (the others) that fit
it. A program can carry several labels, e.g. "monitors once" and "PR(0.80)".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..language import EVA_OBSTACLE_AHEAD, Genome
from ..sim import DEFAULT_PARAMS, SimParams, Trials, TrialTrace, trace
from .measures import trial_measures
from .program import describe

#: Families, in the order the paper's Table 1 uses them.
FAMILIES = ("no monitoring", "monitors once", "periodic", "PR", "DPR", "PR²", "check", "passes beside")
MAJORITY = 0.8  # share of trials needed for "no monitoring" / "monitors once"


@dataclass(frozen=True)
class Label:
    family: str
    confidence: float
    constants: dict[str, float] = field(default_factory=dict)

    @property
    def text(self) -> str:
        if self.family == "PR":
            return f"PR({self.constants['c']:.2f})"
        if self.family == "DPR":
            return f"DPR({self.constants['c']:.2f}, {self.constants['b']:.2f})"
        return self.family


@dataclass(frozen=True)
class Reading:
    trial: int
    value: float
    aim: int  # heading minus goal direction, in 45° steps (0: facing the goal, 1/-1: 45° aside, …)
    moved: float  # distance moved until the next reading or the end
    scaled_moves: int  # MOVEs after it that ran inside a LOOP EVA 3 repeated by a reading
    hit: bool  # a hit before the next reading
    stopped: bool  # the trial stopped before any further move


@dataclass(frozen=True)
class StrategyReading:
    labels: list[Label]
    readings: list[Reading]
    measures: dict[str, float]
    effective_program: str
    reading_dependent_moves: int
    trials: int

    @property
    def families(self) -> list[str]:
        return [label.family for label in self.labels]

    @property
    def text(self) -> str:
        return ", ".join(label.text for label in self.labels) or "unclassified"

    def label(self, family: str) -> Label | None:
        return next((lab for lab in self.labels if lab.family == family), None)

    def as_dict(self) -> dict[str, Any]:
        return {
            "strategy": self.text,
            "labels": [{"family": lab.family, "text": lab.text, "confidence": lab.confidence,
                        "constants": lab.constants} for lab in self.labels],
            "measures": self.measures,
            "effective_program": self.effective_program,
            "reading_dependent_moves": self.reading_dependent_moves,
            "trials": self.trials,
        }


def _readings(t: TrialTrace, step: float) -> list[Reading]:
    out: list[Reading] = []
    current: dict[str, Any] | None = None
    prev = t.start

    def close(stopped_after: bool) -> None:
        if current is not None:
            out.append(Reading(t.trial, current["value"], current["aim"], current["moved"],
                               current["scaled"], current["hit"], stopped_after and current["moved"] == 0))

    last_hits = 0
    for event in t.events:
        if event["op"] == "MONITOR" and event.get("eva") == EVA_OBSTACLE_AHEAD:
            close(False)
            aim = (event["heading"] - t.goal_direction) % 8
            current = {"value": event["value"], "aim": aim - 8 if aim > 4 else aim, "moved": 0.0,
                       "scaled": 0, "hit": False}
        elif event["op"] == "MOVE":
            here = (event["x"], event["y"])
            moved = math.hypot(here[0] - prev[0], here[1] - prev[1])
            if current is not None:
                current["moved"] += moved
                current["hit"] |= event["hits"] > last_hits
            prev = here
            last_hits = event["hits"]
    close(t.measures["end_reason"] == "stop")
    return out


MIN_LAW_CONFIDENCE = 0.5  # a movement law must explain at least half the readings


def _consensus(u: np.ndarray, m: np.ndarray, basis, tolerance: float, intercept: bool):
    """Robust fit of m = b + c·basis(u) (b = 0 unless ``intercept``): the law that explains most
    points within ``tolerance``, found from minimal subsets (one point, or two with different u)
    and refined by least squares on the points it explains. Returns (b, c, share explained).

    Evolved programs are deterministic, so most readings follow their law exactly while a few do
    not (a first reading before a handler is enabled, an extra move every few iterations); a
    least-squares fit over all points would be pulled off by those few.
    """
    x = basis(u)
    pairs = sorted(set(zip(np.round(x, 9).tolist(), np.round(m, 9).tolist(), strict=True)))
    candidates = []
    if intercept:
        for i, (x1, m1) in enumerate(pairs):
            for x2, m2 in pairs[i + 1:]:
                if x2 != x1:
                    c = (m2 - m1) / (x2 - x1)
                    candidates.append((m1 - c * x1, c))
    else:
        candidates = [(0.0, m1 / x1) for x1, m1 in pairs if x1 > 0]
    if not candidates:
        return 0.0, 0.0, 0.0
    cand = np.array(candidates)
    residual = np.abs(m[None, :] - cand[:, :1] - cand[:, 1:] * x[None, :])
    scores = (residual <= tolerance).sum(axis=1)
    b, c = cand[int(np.argmax(scores))]
    inliers = np.abs(m - b - c * x) <= tolerance
    design = np.column_stack([np.ones(inliers.sum()), x[inliers]]) if intercept else x[inliers][:, None]
    coef, *_ = np.linalg.lstsq(design, m[inliers], rcond=None)
    b, c = (coef[0], coef[1]) if intercept else (0.0, coef[0])
    return float(b), float(c), float(np.mean(np.abs(m - b - c * x) <= tolerance))


def _law_points(readings: Sequence[Reading], sensor_range: float) -> tuple[list[Reading], int]:
    """The readings a movement law is fitted on, and their aim: those followed by free movement,
    taken facing the goal, or 45° aside of it where most such readings that see the obstacle are
    (a reading beyond the sensor's range carries no distance: a check aside sees nothing).

    A reading 45° aside still ranges the obstacle near the goal (at about √2 times the distance),
    and a program that reads there, turns to the goal and moves by the reading reduces
    proportionally, in units of that reading: the w = 0.2, 15–18 winner of the paper study reads
    so, with its movement partly in the EVA 3 handler. Readings further aside see the face at a
    slant or not at all.
    """
    free = [r for r in readings if not r.hit and not r.stopped and r.moved > 0]
    by_aim = {aim: [r for r in free if r.aim == aim] for aim in (0, 1, -1)}
    seeing = {aim: sum(r.value < sensor_range for r in points) for aim, points in by_aim.items()}
    aim = max(by_aim, key=lambda a: (seeing[a], a == 0))  # facing wins a tie
    return by_aim[aim], aim


def movement_law(readings: Sequence[Reading], step: float, scaled: bool,
                 sensor_range: float = DEFAULT_PARAMS.sensor_range) -> Label | None:
    """The law of the distance moved after each reading (facing the goal, or 45° aside where
    most are) followed by free movement."""
    points, aim = _law_points(readings, sensor_range)
    if len(points) < 2:
        return None
    u = np.floor(np.array([r.value for r in points]) + 1e-9)
    m = np.array([r.moved for r in points])
    tolerance = step * 1.01  # within one MOVE
    if not scaled:
        a = float(np.median(m))
        explained = float(np.mean(np.abs(m - a) <= tolerance))
        return Label("periodic", explained, {"distance": round(a, 4)}) if explained >= MIN_LAW_CONFIDENCE else None
    linear = lambda v: v  # noqa: E731
    square = lambda v: v**2  # noqa: E731
    # A reduction moves *more* after a larger reading: laws with a slope c ≤ 0 are not reductions.
    candidates = []
    _, c, pr = _consensus(u, m, linear, tolerance, intercept=False)
    if c > 0:
        candidates.append((pr, 0, Label("PR", pr, {"c": round(c, 4)})))
    if len(set(u.tolist())) >= 2:  # a fixed part and a slope need two different readings
        b, c2, dpr = _consensus(u, m, linear, tolerance, intercept=True)
        if b >= step - tolerance / 2 and c2 > 0:
            candidates.append((dpr, 1, Label("DPR", dpr, {"c": round(c2, 4), "b": round(b, 4)})))
    if len(set(u[u > 1].tolist())) >= 2:  # u and u² differ only beyond u = 1
        b3, c3, sq = _consensus(u, m, square, tolerance, intercept=True)
        if c3 > 0:
            constants = {"c": round(c3, 4)} | ({"b": round(b3, 4)} if b3 >= step / 2 else {})
            candidates.append((sq, 2, Label("PR²", sq, constants)))
    if not candidates:
        return None
    share, _, label = max(candidates, key=lambda item: (round(item[0], 6), -item[1]))
    return label if share >= MIN_LAW_CONFIDENCE else None


def _passes_beside(t: TrialTrace, half: float) -> bool:
    """Most of the progress towards the goal's face is made to the side of the obstacle.

    In the face's frame (along = distance from the face plane, side = offset from the obstacle's
    centre line, which is the goal's normal only when the goal sits in the middle of its face), a
    MOVE that lowers ``along`` while |side| > half is a move beside the obstacle; a program that
    makes at least half its progress (and at least half a unit of it) that way aims beside.
    """
    nx, ny = t.start[0] - t.goal[0], t.start[1] - t.goal[1]
    norm = math.hypot(nx, ny) or 1.0
    nx, ny = nx / norm, ny / norm
    along_before = t.start_distance
    progress = beside = 0.0
    for e in t.events:
        if e["op"] != "MOVE":
            continue
        dx, dy = e["x"] - t.goal[0], e["y"] - t.goal[1]
        # The obstacle is centred on the origin: its centre line is the normal through (0, 0).
        along, side = dx * nx + dy * ny, -e["x"] * ny + e["y"] * nx
        gain = along_before - along
        if gain > 1e-12:
            progress += gain
            if abs(side) > half + 1e-9:
                beside += gain
        along_before = along
    return progress >= 0.5 and beside >= 0.5 * progress


def _stops_on_sight(t: TrialTrace, readings: list[Reading], sensor_range: float) -> bool:
    """The trial stopped after the first reading that saw the obstacle (the earlier saw nothing)."""
    return (
        t.measures["end_reason"] == "stop"
        and len(readings) >= 1
        and readings[-1].value < sensor_range
        and all(r.value >= sensor_range for r in readings[:-1])
    )


def read_strategy(
    genome: Genome, trials: Trials, params: SimParams = DEFAULT_PARAMS, traces: list[TrialTrace] | None = None
) -> StrategyReading:
    """Classify ``genome`` from its behaviour on ``trials`` (traced here unless given)."""
    traces = trace(genome, trials, params) if traces is None else traces
    step = params.step_length
    half = params.obstacle_size / 2
    program = describe(genome, language=params.language)
    scaled = any(m.scaled for m in program.moves)
    per_trial = [_readings(t, step) for t in traces]
    readings = [r for rs in per_trial for r in rs]
    counts = np.array([len(rs) for rs in per_trial])
    n = len(traces)
    labels: list[Label] = []
    none_share = float(np.mean(counts == 0))
    once_share = float(np.mean(counts == 1))
    if none_share >= MAJORITY:
        labels.append(Label("no monitoring", none_share))
    elif once_share >= MAJORITY:
        labels.append(Label("monitors once", once_share))
    if readings:
        unseen = np.mean([r.value >= params.sensor_range for r in readings])
        read_trials = [i for i in range(n) if counts[i] > 0]
        on_sight = np.mean([_stops_on_sight(traces[i], per_trial[i], params.sensor_range) for i in read_trials])
        if unseen >= 0.3 and on_sight >= 0.5:
            labels.append(Label("check", float(on_sight)))
        elif none_share < MAJORITY:
            several = float(np.mean(counts >= 2))
            law = movement_law(readings, step, scaled, params.sensor_range)
            if law is not None and (law.family != "periodic" or several >= 0.5):
                labels.append(law)
    beside = float(np.mean([_passes_beside(t, half) for t in traces]))
    if beside >= 0.3:
        labels.append(Label("passes beside", beside))
    measures = trial_measures([t.measures for t in traces])
    return StrategyReading(labels, readings, measures, program.effective, program.reading_dependent_moves, n)
