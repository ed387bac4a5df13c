"""The world: an obstacle, seeded (start, goal) pairs, and the counter-based noise stream.

Geometry. The obstacle is a square centred on the origin. Face f ∈ {0, 1, 2, 3} is the face whose
outward normal points at 90°·f (counter-clockwise from +x). The goal is the middle of a face; the
start lies on that face's normal through the goal at distance d, so a robot facing the goal sees
the obstacle straight ahead at distance d. Headings are the 8 compass directions, in units of 45°
counter-clockwise from +x.

Randomness. Every draw is a pure function of explicit integers: pair i of a stream is drawn from
``SeedSequence([seed, PAIRS, stream, i])`` and its sensor noise from
``SeedSequence([seed, NOISE, noise_stream, i])``. The k-th reading of trial i therefore uses the
k-th standard normal of its own stream, whatever order trials or genomes are evaluated in, and
asking for more pairs only appends pairs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import DEFAULT_PARAMS, SimParams

# Domains keep the pair and noise draws of one seed independent of each other.
_PAIRS_DOMAIN = 1
_NOISE_DOMAIN = 2

#: Stream numbers: training pairs of a run, and test pairs of a condition. (Stream 2 is the
#: yardsticks' simulated pairs.) Judging pairs: many fresh pairs of a condition on which the
#: analysis measures a program's share of the margin precisely; no run or tuned baseline sees them.
TRAIN_STREAM = 0
TEST_STREAM = 1
JUDGING_STREAM = 3

#: The largest seed: seeds are stored in SQLite INTEGER columns (signed 64-bit).
MAX_SEED = 2**63 - 1

_SQRT_HALF = np.sqrt(0.5)
#: Unit vectors of the 8 headings (index = heading).
HEADING_DX = np.array([1.0, _SQRT_HALF, 0.0, -_SQRT_HALF, -1.0, -_SQRT_HALF, 0.0, _SQRT_HALF])
HEADING_DY = np.array([0.0, _SQRT_HALF, 1.0, _SQRT_HALF, 0.0, -_SQRT_HALF, -1.0, -_SQRT_HALF])


@dataclass(frozen=True)
class Pairs:
    """(start, goal) pairs with the robot's initial heading and the goal's direction (EVA 2)."""

    start_x: np.ndarray
    start_y: np.ndarray
    goal_x: np.ndarray
    goal_y: np.ndarray
    heading: np.ndarray  # initial heading, 0..7
    goal_direction: np.ndarray  # direction from start to goal, 0..7
    start_distance: np.ndarray

    def __len__(self) -> int:
        return len(self.start_x)


@dataclass(frozen=True)
class Trials:
    """Pairs plus the sensor noise level w and each trial's row of standard normals."""

    pairs: Pairs
    noise: float  # w: a reading's variance is w times the true distance
    normals: np.ndarray  # (trials, step_budget): the k-th reading of trial i uses normals[i, k]

    def __len__(self) -> int:
        return len(self.pairs)


def max_distance(params: SimParams = DEFAULT_PARAMS) -> float:
    """The farthest start distance the model can mean: the sensor's range. A start farther than
    it could not be read at the start; farther still, no step budget could walk it."""
    return params.sensor_range


def max_noise(params: SimParams = DEFAULT_PARAMS) -> float:
    """The largest noise w the model can mean: the sensor's range. A reading at distance t has
    standard deviation √(w·t); with w ≤ range it stays within the range for every t the sensor
    sees, and beyond that every reading is noise wider than all the sensor can report."""
    return params.sensor_range


def check_condition(noise: float, distance: tuple[float, float], params: SimParams = DEFAULT_PARAMS) -> None:
    """ValueError (one line) unless noise w and the distance range lie within the model's bounds."""
    if not (np.isfinite(noise) and 0 <= noise <= max_noise(params)):
        raise ValueError(f"noise w must be a number from 0 to {max_noise(params):g} (the sensor's range), got {noise:g}")
    lo, hi = _check_distance_range(distance)
    if hi > max_distance(params):
        raise ValueError(f"distance must be at most {max_distance(params):g} (the sensor's range), got {hi:g}")


def _check_distance_range(distance: tuple[float, float]) -> tuple[float, float]:
    lo, hi = (float(v) for v in distance)
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise ValueError(f"distance range must be finite, got {lo}-{hi}")
    if lo <= 0:
        raise ValueError(f"distance must be positive, got {lo:g}")
    if lo > hi:
        raise ValueError(f"distance range {lo:g}-{hi:g} has lo > hi")
    return lo, hi


#: The largest table of reading errors one set of trials may hold (trials × step budget, 8 bytes
#: each): a request beyond it is refused before anything is drawn. Callers that need more trials
#: take them in pieces (``first``), which give the same pairs and readings.
MAX_NOISE_TABLE_BYTES = 1 << 30


def generate_pairs(
    seed: int,
    count: int,
    distance: tuple[float, float],
    params: SimParams = DEFAULT_PARAMS,
    stream: int = TRAIN_STREAM,
    first: int = 0,
) -> Pairs:
    """Pairs ``first`` … ``first + count − 1``: distance uniform in [lo, hi], a uniform face and initial heading."""
    if count < 1:
        raise ValueError(f"number of pairs must be positive, got {count}")
    if first < 0:
        raise ValueError(f"the first pair's index must be non-negative, got {first}")
    lo, hi = _check_distance_range(distance)
    rows = np.empty((count, 4))
    for i in range(count):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), _PAIRS_DOMAIN, stream, first + i]))
        rows[i, :3] = (rng.uniform(lo, hi), rng.integers(0, 4), rng.integers(0, 8))
        # Drawn after the others, and only when used, so the distance, face and heading of pair i
        # are the same whatever the goal placement.
        rows[i, 3] = rng.uniform(-1.0, 1.0) if params.goal_spread > 0 else 0.0
    return place_pairs(rows[:, 0], rows[:, 1].astype(np.int64), rows[:, 2].astype(np.int64), params,
                       offsets=rows[:, 3])


def check_table_size(count: int, budget: int) -> None:
    """Refuse, before drawing anything, a noise table over MAX_NOISE_TABLE_BYTES."""
    if count * budget * 8 > MAX_NOISE_TABLE_BYTES:
        most = MAX_NOISE_TABLE_BYTES // (8 * budget)
        raise ValueError(f"{count} trials at a step budget of {budget} need a {count * budget * 8 / 2**30:.1f} GiB "
                         f"noise table; at most {most} trials at a time (the limit is "
                         f"{MAX_NOISE_TABLE_BYTES / 2**30:g} GiB)")


def noise_table(seed: int, count: int, budget: int, noise_stream: int = TRAIN_STREAM, first: int = 0) -> np.ndarray:
    """(count, budget) standard normals; row i is trial ``first + i``'s stream of reading errors."""
    check_table_size(count, budget)
    table = np.empty((count, budget))
    for i in range(count):
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), _NOISE_DOMAIN, noise_stream, first + i]))
        table[i] = rng.standard_normal(budget)
    return table


def make_trials(
    seed: int,
    count: int,
    distance: tuple[float, float],
    noise: float,
    params: SimParams = DEFAULT_PARAMS,
    stream: int = TRAIN_STREAM,
    noise_stream: int | None = None,
    first: int = 0,
) -> Trials:
    """Pairs ``first`` … of ``stream`` with noise w; the noise stream defaults to the pair stream."""
    check_condition(noise, distance, params)  # no trials of a world the model cannot mean
    check_table_size(count, params.step_budget)
    pairs = generate_pairs(seed, count, distance, params, stream, first)
    normals = noise_table(seed, count, params.step_budget, stream if noise_stream is None else noise_stream, first)
    return Trials(pairs=pairs, noise=float(noise), normals=normals)


def place_pairs(
    distances, faces=0, headings=None, params: SimParams = DEFAULT_PARAMS, offsets=0.0
) -> Pairs:
    """Pairs at chosen distances and faces (for tests and hand analysis); heading None: facing the goal.

    ``offsets`` in [−1, 1] place the goal along its face: the goal sits offset × goal_spread × half
    the face's length from the face's middle, counter-clockwise positive (0: the middle).
    """
    d = np.atleast_1d(np.asarray(distances, dtype=np.float64))
    face = np.broadcast_to(np.asarray(faces, dtype=np.int64), d.shape) % 4
    half = params.obstacle_size / 2.0
    normal_x, normal_y = HEADING_DX[2 * face], HEADING_DY[2 * face]
    along = np.broadcast_to(np.asarray(offsets, dtype=np.float64), d.shape) * params.goal_spread * half
    goal_x = normal_x * half - normal_y * along  # the face's tangent is the normal turned by +90°
    goal_y = normal_y * half + normal_x * along
    goal_direction = (2 * face + 4) % 8
    heading = goal_direction if headings is None else np.broadcast_to(np.asarray(headings, dtype=np.int64), d.shape) % 8
    return Pairs(
        start_x=goal_x + normal_x * d,
        start_y=goal_y + normal_y * d,
        goal_x=goal_x,
        goal_y=goal_y,
        heading=np.array(heading, dtype=np.int64),
        goal_direction=goal_direction,
        start_distance=d,
    )


def fixed_trials(
    pairs: Pairs, noise: float = 0.0, normals=None, params: SimParams = DEFAULT_PARAMS
) -> Trials:
    """Trials of given pairs; ``normals`` (rows of reading errors) default to zeros."""
    table = np.zeros((len(pairs), params.step_budget))
    if normals is not None:
        given = np.atleast_2d(np.asarray(normals, dtype=np.float64))
        table[:, : given.shape[1]] = given
    return Trials(pairs=pairs, noise=float(noise), normals=table)


@dataclass(frozen=True)
class Condition:
    """An experimental condition: sensor noise w and the range of start distances."""

    noise: float
    distance: tuple[float, float]

    def __post_init__(self) -> None:
        if not (np.isfinite(self.noise) and self.noise >= 0):
            raise ValueError(f"noise w must be a non-negative number, got {self.noise}")
        object.__setattr__(self, "noise", float(self.noise))
        object.__setattr__(self, "distance", _check_distance_range(self.distance))

    def trials(
        self,
        seed: int,
        count: int,
        params: SimParams = DEFAULT_PARAMS,
        stream: int = TRAIN_STREAM,
        noise_stream: int | None = None,
        first: int = 0,
    ) -> Trials:
        return make_trials(seed, count, self.distance, self.noise, params, stream, noise_stream, first)

    def label(self) -> str:
        lo, hi = self.distance
        return f"w={self.noise:g}, d={lo:g}-{hi:g}"

    def as_dict(self) -> dict[str, object]:
        return {"noise": self.noise, "distance": list(self.distance)}
