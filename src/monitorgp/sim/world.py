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

Drawing. A SeedSequence and a generator per pair cost more than the draws themselves, so the
seeding is done here for all pairs at once (:func:`generator_states`: numpy's SeedSequence
hashing and PCG64 seeding, word for word, checked against numpy in tests/test_simulator.py), and
one generator set to each pair's state draws exactly what ``default_rng(SeedSequence(...))``
would. A trial's reading errors are drawn for its first NOISE_WIDTH readings only, a prefix of
the same stream; the few trials that read more are drawn again in full when a reading needs it
(:meth:`Trials.widened`), with the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .params import DEFAULT_PARAMS, SimParams

# Domains keep the pair and noise draws of one seed independent of each other.
_PAIRS_DOMAIN = 1
_NOISE_DOMAIN = 2
_STRATA_DOMAIN = 3

#: Stream numbers: training pairs of a run, and test pairs of a condition. (Stream 2 is the
#: yardsticks' simulated pairs.) Judging pairs: many fresh pairs of a condition on which the
#: analysis measures a program's share of the margin precisely; no run or tuned baseline sees them.
#: Choosing pairs: as many again, of the judging seed, on which the judge chooses a cell's best
#: known program, so that the bar a share is measured against is not the largest of many noisy
#: means on the pairs it is measured on.
TRAIN_STREAM = 0
TEST_STREAM = 1
JUDGING_STREAM = 3
CHOOSING_STREAM = 4
#: The judging pairs' seed domain (Condition.judging_seed).
_JUDGING_DOMAIN = 26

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
class NoiseSource:
    """Where a table of reading errors was drawn from, to draw it wider: its seed, noise stream,
    first trial and the step budget (a trial never reads more often)."""

    seed: int
    noise_stream: int
    first: int
    budget: int


@dataclass(frozen=True)
class Trials:
    """Pairs plus the sensor noise level w and each trial's row of standard normals.

    ``normals[i, k]`` is the k-th reading error of trial i. A table drawn from a noise stream may
    hold only its first readings' errors (``source`` says how to draw the rest: the evaluator
    asks for :meth:`widened` when a trial reads more often); one given by hand (``source``
    None) holds a row for every step.
    """

    pairs: Pairs
    noise: float  # w: a reading's variance is w times the true distance
    normals: np.ndarray  # (trials, width): width the step budget, or fewer with a source
    source: NoiseSource | None = None

    def __len__(self) -> int:
        return len(self.pairs)

    @property
    def complete(self) -> bool:
        """Whether the table holds an error for every reading a trial can take."""
        return self.source is None or self.normals.shape[1] >= self.source.budget

    def widened(self) -> Trials:
        """These trials with every reading's error (the same numbers, more of them). The wider
        table replaces this one's, so whoever holds these trials reads it from now on."""
        if not self.complete:
            src = self.source
            object.__setattr__(self, "normals",
                               noise_table(src.seed, len(self), src.budget, src.noise_stream, src.first))
        return self

    def renoised(self, noise_stream: int) -> Trials:
        """These pairs with every reading's error from noise stream ``noise_stream``: what drawing
        the same trials with that noise stream gives (then :meth:`widened`), without drawing the
        pairs again."""
        src = self.source
        if src is None:
            raise ValueError("trials given by hand have no noise stream to draw again from")
        normals = noise_table(src.seed, len(self), src.budget, noise_stream, src.first)
        return Trials(pairs=self.pairs, noise=self.noise, normals=normals,
                      source=NoiseSource(src.seed, noise_stream, src.first, src.budget))

    def rows(self, start: int, stop: int) -> Trials:
        """Trials ``start`` … ``stop`` − 1 (views, not copies): the same pairs and readings as
        drawing them alone (``first=start``), without drawing them again."""
        p = self.pairs
        pairs = Pairs(*(getattr(p, f.name)[start:stop] for f in fields(Pairs)))
        source = None if self.source is None else NoiseSource(
            self.source.seed, self.source.noise_stream, self.source.first + start, self.source.budget)
        return Trials(pairs=pairs, noise=self.noise, normals=self.normals[start:stop], source=source)


def max_distance(params: SimParams = DEFAULT_PARAMS) -> float:
    """The farthest start distance the model can mean: the sensor's range. A start farther than
    it could not be read at the start; farther still, no step budget could walk it."""
    return params.sensor_range


def max_noise(params: SimParams = DEFAULT_PARAMS) -> float:
    """The largest noise w the model can mean: the sensor's range. A reading at distance t has
    standard deviation √(w·t); with w ≤ range it stays within the range for every t the sensor
    sees, and beyond that every reading is noise wider than all the sensor can report."""
    return params.sensor_range


def noise_problem(noise: float, params: SimParams = DEFAULT_PARAMS) -> str | None:
    """What is wrong with noise level ``noise`` under ``params`` (None: nothing): the one rule every
    command, experiment file and condition is checked by."""
    if not (np.isfinite(noise) and 0 <= noise <= max_noise(params)):
        return f"noise w must be a number from 0 to {max_noise(params):g} (the sensor's range), got {noise:g}"
    return None


def check_condition(noise: float, distance: tuple[float, float], params: SimParams = DEFAULT_PARAMS) -> None:
    """ValueError (one line) unless noise w and the distance range lie within the model's bounds."""
    problem = noise_problem(noise, params)
    if problem is not None:
        raise ValueError(problem)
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
    for i, rng in enumerate(_generators(seed, _PAIRS_DOMAIN, stream, first, count)):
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


def noise_table(seed: int, count: int, budget: int, noise_stream: int = TRAIN_STREAM, first: int = 0,
                width: int | None = None) -> np.ndarray:
    """(count, width) standard normals, width the budget unless given: row i is the first
    ``width`` of trial ``first + i``'s stream of reading errors."""
    check_table_size(count, budget)
    width = budget if width is None else min(width, budget)
    table = np.empty((count, width))
    for i, rng in enumerate(_generators(seed, _NOISE_DOMAIN, noise_stream, first, count)):
        table[i] = rng.standard_normal(width)
    return table


#: Reading errors drawn at first for each trial (its first readings'): a prefix of its stream, as
#: many as nearly every trial needs (a trial that reads more has its row drawn in full).
NOISE_WIDTH = 64


# ----------------------------------------------------------------------------- seeding, all at once
#
# numpy.random.SeedSequence and PCG64's seeding, as numpy computes them (bit_generator.pyx,
# _pcg64.pyx, pcg64.c), for a run of consecutive pair indices at once; tests/test_simulator.py
# checks them against numpy's own on seeds of one and two words, every stream and domain.

_INIT_A, _MULT_A = np.uint32(0x43B0D7E5), np.uint32(0x931E8875)
_INIT_B, _MULT_B = np.uint32(0x8B51F9DD), np.uint32(0x58F38DED)
_MIX_L, _MIX_R = np.uint32(0xCA01F9DD), np.uint32(0x4973F715)
_POOL = 4
_PCG_MULTIPLIER = (2549297995355413924 << 64) + 4865540595714422341
_MASK_128 = (1 << 128) - 1


def _words(n: int) -> list[int]:
    """An integer's 32-bit words, least significant first, as SeedSequence reads it."""
    out = []
    while True:
        out.append(n & 0xFFFFFFFF)
        n >>= 32
        if n == 0:
            return out


def generator_states(seed: int, domain: int, stream: int, first: int, count: int) -> list[tuple[int, int]]:
    """The PCG64 (state, increment) of ``default_rng(SeedSequence([seed, domain, stream, i]))``
    for i = first … first + count − 1."""
    if first < 0 or first + count > 2**32:
        raise ValueError(f"pair indices must lie in [0, 2^32), got {first}..{first + count - 1}")
    prefix = _words(int(seed)) + _words(int(domain)) + _words(int(stream))
    entropy = np.empty((count, len(prefix) + 1), dtype=np.uint32)
    entropy[:, :-1] = np.array(prefix, dtype=np.uint32)
    entropy[:, -1] = np.arange(first, first + count, dtype=np.uint64).astype(np.uint32)
    with np.errstate(over="ignore"):
        hash_const = np.full(count, _INIT_A, dtype=np.uint32)

        def hashmix(value):
            nonlocal hash_const
            value = value ^ hash_const
            hash_const = hash_const * _MULT_A
            value = value * hash_const
            return value ^ (value >> np.uint32(16))

        def mix(x, y):
            result = _MIX_L * x - _MIX_R * y
            return result ^ (result >> np.uint32(16))

        words = entropy.shape[1]
        pool = [hashmix(entropy[:, i] if i < words else np.zeros(count, dtype=np.uint32)) for i in range(_POOL)]
        for source in range(_POOL):
            for target in range(_POOL):
                if source != target:
                    pool[target] = mix(pool[target], hashmix(pool[source]))
        for source in range(_POOL, words):
            for target in range(_POOL):
                pool[target] = mix(pool[target], hashmix(entropy[:, source]))
        # generate_state(4, uint64): eight words from the pool, read as four little-endian 64-bit words
        hash_b = np.full(count, _INIT_B, dtype=np.uint32)
        state = np.empty((count, 8), dtype=np.uint32)
        for i in range(8):
            value = pool[i % _POOL] ^ hash_b
            hash_b = hash_b * _MULT_B
            value = value * hash_b
            state[:, i] = value ^ (value >> np.uint32(16))
    seeds = state.astype("<u4").view("<u8").reshape(count, 4).tolist()
    out = []
    for s0, s1, i0, i1 in seeds:  # pcg64_set_seed: state = (s0, s1), sequence = (i0, i1)
        increment = ((((i0 << 64) | i1) << 1) | 1) & _MASK_128
        value = (increment + ((s0 << 64) | s1)) & _MASK_128  # one step from 0, plus the seed
        value = (value * _PCG_MULTIPLIER + increment) & _MASK_128  # and one more step
        out.append((value, increment))
    return out


def _generators(seed: int, domain: int, stream: int, first: int, count: int):
    """One generator, set in turn to the state of each pair's ``default_rng(SeedSequence(...))``:
    it draws what those would (yields the same generator, reset for each pair)."""
    bits = np.random.PCG64(0)
    generator = np.random.Generator(bits)
    state = bits.state
    for value, increment in generator_states(seed, domain, stream, first, count):
        state["state"]["state"], state["state"]["inc"] = value, increment
        state["has_uint32"], state["uinteger"] = 0, 0
        bits.state = state
        yield generator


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
    source = NoiseSource(int(seed), stream if noise_stream is None else noise_stream, first, params.step_budget)
    normals = noise_table(seed, count, params.step_budget, source.noise_stream, first, NOISE_WIDTH)
    return Trials(pairs=pairs, noise=float(noise), normals=normals, source=source)


def stratified(trials: Trials, distance: tuple[float, float], groups: tuple[int, ...], seed: int) -> Trials:
    """The same trials with their start distances spread over strata (faces, headings, goals and
    reading errors unchanged).

    The pairs are taken in consecutive groups of the sizes given (their sum the number of
    trials); in a group of n, pair i's uniform draw u in [0, 1) becomes (π(i) + u) / n for a
    permutation π drawn from ``seed``, so each group holds one start in each n-th of the range. A
    few i.i.d. starts leave parts of a range empty by chance (with 120 in 2–10, none below 2.1 about
    one time in five), and a program can then fit the gap; in strata it cannot.
    """
    lo, hi = _check_distance_range(distance)
    if sum(groups) != len(trials) or min(groups, default=1) < 1:
        raise ValueError(f"strata of {groups} pairs do not cut {len(trials)} trials")
    p = trials.pairs
    if hi == lo:
        return trials
    u = (p.start_distance - lo) / (hi - lo)
    order = np.random.default_rng(np.random.SeedSequence([int(seed), _STRATA_DOMAIN]))
    spread = np.empty(len(u))
    at = 0
    for n in groups:
        spread[at:at + n] = lo + (hi - lo) * (order.permutation(n) + u[at:at + n]) / n
        at += n
    face = ((p.goal_direction - 4) % 8) // 2
    normal_x, normal_y = HEADING_DX[2 * face], HEADING_DY[2 * face]
    pairs = Pairs(start_x=p.goal_x + normal_x * spread, start_y=p.goal_y + normal_y * spread, goal_x=p.goal_x,
                  goal_y=p.goal_y, heading=p.heading, goal_direction=p.goal_direction, start_distance=spread)
    return Trials(pairs=pairs, noise=trials.noise, normals=trials.normals, source=trials.source)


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

    def test_trials(self, seed: int, count: int, params: SimParams = DEFAULT_PARAMS) -> Trials:
        """The condition's test pairs of ``seed`` (a cell's test seed): what a run's result is
        retested on, and the report's tables."""
        return self.trials(seed, count, params, stream=TEST_STREAM)

    def judging_seed(self) -> int:
        """The judging pairs' seed: of the condition alone, the same for every experiment, setting
        and store, so that programs judged anywhere are judged on the same pairs."""
        entropy = [_JUDGING_DOMAIN, *(int(round(v * 1_000_000)) for v in (self.noise, *self.distance))]
        return int(np.random.SeedSequence(entropy).generate_state(1)[0])

    def judging_trials(self, count: int, params: SimParams = DEFAULT_PARAMS) -> Trials:
        """The condition's judging pairs: fresh pairs no run, tuning or test saw."""
        return self.trials(self.judging_seed(), count, params, stream=JUDGING_STREAM)

    def choosing_trials(self, count: int, params: SimParams = DEFAULT_PARAMS) -> Trials:
        """The condition's choosing pairs: fresh pairs, apart from the judging pairs, on which the
        judge chooses the best known program that the judging pairs then measure."""
        return self.trials(self.judging_seed(), count, params, stream=CHOOSING_STREAM)

    def label(self) -> str:
        lo, hi = self.distance
        return f"w={self.noise:g}, d={lo:g}-{hi:g}"

    def as_dict(self) -> dict[str, object]:
        return {"noise": self.noise, "distance": list(self.distance)}
