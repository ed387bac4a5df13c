"""The evaluator's Python API: genomes × trials → fitness and per-trial measures, and traces.

``evaluate`` is pure (no I/O, no global state besides the default thread count, which cannot change
results): the same genomes and trials always give the same numbers.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field

import numba
import numpy as np

from ..language import (
    DEFAULT_LANGUAGE,
    EVA_OBSTACLE_AHEAD,
    OP_KEYWORD,
    Genome,
    GenomeBatch,
    Op,
    decode,
    format_command,
)
from . import kernel
from .params import DEFAULT_PARAMS, SimParams
from .world import Trials

MEASURE_NAMES = kernel.MEASURE_NAMES
END_REASONS = {kernel.END_OF_PROGRAM: "end", kernel.END_STOP: "stop", kernel.END_BUDGET: "budget"}

#: The largest table of per-trial measures (genomes × trials × measures) or of trace events
#: (trials × step budget × fields) one call builds, 8 bytes a number: beyond it a call is refused
#: before it allocates. :func:`mean_fitness` needs no such table and takes any number of genomes.
MAX_TABLE_BYTES = 1 << 30


def _check_table(what: str, numbers: int, advice: str) -> None:
    if numbers * 8 > MAX_TABLE_BYTES:
        raise ValueError(f"{what} would take {numbers * 8 / 2**30:.1f} GiB, over the limit of "
                         f"{MAX_TABLE_BYTES / 2**30:g} GiB; {advice}")


@dataclass(frozen=True)
class Evaluation:
    """Result of :func:`evaluate`: mean fitness per genome and every per-trial measure."""

    fitness: np.ndarray  # (genomes,)
    measures: np.ndarray  # (genomes, trials, len(MEASURE_NAMES))

    def measure(self, name: str) -> np.ndarray:
        """(genomes, trials) array of one measure, e.g. ``"final_distance"``."""
        return self.measures[..., MEASURE_NAMES.index(name)]

    @property
    def executed_commands(self) -> int:
        return int(self.measures[..., kernel.M_STEPS].sum())


def as_batch(genomes: GenomeBatch | Genome | Sequence[Genome]) -> GenomeBatch:
    if isinstance(genomes, GenomeBatch):
        return genomes
    if isinstance(genomes, Genome):
        return GenomeBatch.from_genomes([genomes])
    return GenomeBatch.from_genomes(list(genomes))


@contextmanager
def thread_count(threads: int | None):
    """Run the compiled evaluator on ``threads`` threads by default within the block (None: leave
    the setting as it is; it starts at numba's thread count, NUMBA_NUM_THREADS)."""
    global _default_threads
    before = _default_threads
    if threads is not None:
        _default_threads = max(1, int(threads))
    try:
        yield
    finally:
        _default_threads = before


#: The evaluator's threads when a call names none (thread_count changes it).
_default_threads = max(1, numba.config.NUMBA_NUM_THREADS)
#: Genomes per piece of a batch shared among threads: enough to spread a piece's working arrays,
#: few enough that the threads finish together.
PIECE = 16
_pool: tuple[ThreadPoolExecutor, int] | None = None  # (the pool, its threads)
_pool_lock = threading.Lock()


def _threads_pool(threads: int) -> ThreadPoolExecutor:
    """The process's pool of evaluator threads, grown to ``threads`` as needed."""
    global _pool
    with _pool_lock:
        if _pool is None or _pool[1] < threads:
            if _pool is not None:
                _pool[0].shutdown(wait=False)
            _pool = (ThreadPoolExecutor(max_workers=threads, thread_name_prefix="monitorgp-evaluator"), threads)
        return _pool[0]


def _run_kernel(inputs: tuple, measures: np.ndarray, threads: int | None) -> np.ndarray:
    """Each genome's mean fitness (and every measure) of the batch, on ``threads`` threads.

    The compiled kernel releases the GIL; the batch is cut into pieces that the threads take in
    turn, so a slow genome holds up only its own piece.
    """
    program, world, kp = inputs
    count = program[0].shape[0]
    fitness = np.empty(count)
    threads = min(_default_threads if threads is None else max(1, int(threads)), -(-count // PIECE))
    if threads <= 1 or numba.config.DISABLE_JIT:
        kernel.evaluate_genomes(program, world, kp, measures, fitness, 0, count)
        return fitness
    pieces = iter(range(0, count, PIECE))
    lock = threading.Lock()

    def work() -> None:
        while True:
            with lock:
                first = next(pieces, None)
            if first is None:
                return
            kernel.evaluate_genomes(program, world, kp, measures, fitness, first, min(count, first + PIECE))

    pool = _threads_pool(threads - 1)
    helpers = [pool.submit(work) for _ in range(threads - 1)]
    work()  # this thread takes pieces too
    for helper in helpers:
        helper.result()
    return fitness


def _kernel_inputs(batch: GenomeBatch, trials: Trials, params: SimParams) -> tuple:
    """(program, world, kernel parameters): the argument tuples of the compiled kernel."""
    if trials.complete and trials.normals.shape[1] < params.step_budget:
        raise ValueError("the trials' noise table is shorter than the step budget")
    d = decode(batch, params.language)
    pairs = trials.pairs
    program = (d.ops, d.argument, d.threshold, d.main_end, d.handler_start, d.handler_end)
    world = (
        np.ascontiguousarray(pairs.start_x, dtype=np.float64),
        np.ascontiguousarray(pairs.start_y, dtype=np.float64),
        np.ascontiguousarray(pairs.heading, dtype=np.int64),
        np.ascontiguousarray(pairs.goal_x, dtype=np.float64),
        np.ascontiguousarray(pairs.goal_y, dtype=np.float64),
        np.ascontiguousarray(pairs.goal_direction, dtype=np.int64),
        np.ascontiguousarray(trials.normals, dtype=np.float64),
    )
    return program, world, params.kernel_vector(trials.noise)


def evaluate(
    genomes: GenomeBatch | Genome | Sequence[Genome],
    trials: Trials,
    params: SimParams = DEFAULT_PARAMS,
    threads: int | None = None,
) -> Evaluation:
    """Run every genome on every trial. Parallel over genomes; results independent of threads."""
    batch = as_batch(genomes)
    _check_table(f"the measures of {len(batch)} genomes on {len(trials)} trials", len(batch) * len(trials)
                 * len(MEASURE_NAMES), "evaluate fewer at a time, or ask only for mean_fitness")
    measures = np.empty((len(batch), len(trials), len(MEASURE_NAMES)))  # the kernel fills all
    while True:
        fitness = _run_kernel(_kernel_inputs(batch, trials, params), measures, threads)
        if not _needs_wider(measures, trials):
            return Evaluation(fitness=fitness, measures=measures)
        trials = trials.widened()


def _needs_wider(measures: np.ndarray, trials: Trials) -> bool:
    """Whether a trial stopped for a reading error its noise table does not hold yet (the
    evaluation is then done again on the table drawn in full: the same numbers, more of them)."""
    return not trials.complete and bool((measures[..., kernel.M_END_REASON] == kernel.END_WIDER).any())


def mean_fitness(
    genomes: GenomeBatch | Genome | Sequence[Genome],
    trials: Trials,
    params: SimParams = DEFAULT_PARAMS,
    threads: int | None = None,
    block_bytes: int = 64 << 20,
) -> np.ndarray:
    """Each genome's mean fitness, as :func:`evaluate` gives it, in blocks of genomes whose
    measures take at most ``block_bytes``: memory stays bounded for any number of genomes."""
    batch = as_batch(genomes)
    per_genome = len(trials) * len(MEASURE_NAMES) * 8
    size = max(1, block_bytes // per_genome)
    if size >= len(batch):
        return evaluate(batch, trials, params, threads).fitness
    parts = [evaluate(batch.slice(i, i + size), trials, params, threads).fitness for i in range(0, len(batch), size)]
    return np.concatenate(parts)


@dataclass(frozen=True)
class TrialTrace:
    """One trial of a traced program: its pair, its measures and every executed command."""

    trial: int
    start: tuple[float, float]
    goal: tuple[float, float]
    start_heading: int
    goal_direction: int
    start_distance: float
    measures: dict[str, float]
    events: list[dict[str, object]] = field(default_factory=list)

    @property
    def monitoring_points(self) -> list[dict[str, object]]:
        """Events of ``MONITOR EVA 3``: where the robot read its range sensor, and the reading."""
        return [e for e in self.events if e["op"] == "MONITOR" and e["eva"] == EVA_OBSTACLE_AHEAD]


def outcomes(genome: Genome, trials: Trials, params: SimParams = DEFAULT_PARAMS, first: int = 0,
             threads: int | None = None) -> list[TrialTrace]:
    """Each trial of one program as :func:`trace` gives it, without the events (no trace table);
    trials are numbered from ``first``."""
    measures = evaluate(genome, trials, params, threads).measures[0]
    return [_trial(trials, t, first + t, measures[t], []) for t in range(len(trials))]


def _trial(trials: Trials, t: int, number: int, measures: np.ndarray, events: list) -> TrialTrace:
    pairs = trials.pairs
    return TrialTrace(
        trial=number,
        start=(float(pairs.start_x[t]), float(pairs.start_y[t])),
        goal=(float(pairs.goal_x[t]), float(pairs.goal_y[t])),
        start_heading=int(pairs.heading[t]),
        goal_direction=int(pairs.goal_direction[t]),
        start_distance=float(pairs.start_distance[t]),
        measures=_measure_dict(measures),
        events=events,
    )


def trace(
    genome: Genome, trials: Trials, params: SimParams = DEFAULT_PARAMS, first: int = 0
) -> list[TrialTrace]:
    """Run one program on every trial, recording each executed command (same semantics); trials
    are numbered from ``first``."""
    batch = GenomeBatch.from_genomes([genome])
    count = len(trials)
    _check_table(f"the trace of {count} trials", count * params.step_budget * len(kernel.TRACE_NAMES),
                 "trace fewer trials at a time")
    measures = np.zeros((1, count, len(MEASURE_NAMES)))
    traces = np.zeros((count, params.step_budget, len(kernel.TRACE_NAMES)))
    event_counts = np.zeros(count, dtype=np.int64)
    program, world, kp = _kernel_inputs(batch, trials, params)
    # The kernel's own function for a genome's trials, compiled with a trace (and taking no fast
    # path: a trace shows every command).
    kernel.run_genome(0, program, world, kp, False, measures, traces, event_counts,
                      kernel.scratch_arrays(program[0].shape[1] + 1))
    if _needs_wider(measures, trials):
        trials = trials.widened()
        program, world, kp = _kernel_inputs(batch, trials, params)
        kernel.run_genome(0, program, world, kp, False, measures, traces, event_counts,
                          kernel.scratch_arrays(program[0].shape[1] + 1))
    canon = params.language.canonical_commands(genome.commands)
    texts = [format_command(*c, params.language) for c in canon]
    return [_trial(trials, t, first + t, measures[0, t], _events(traces[t, : event_counts[t]], canon, texts))
            for t in range(count)]


def _measure_dict(row: np.ndarray) -> dict[str, float]:
    out: dict[str, float] = {name: float(row[i]) for i, name in enumerate(MEASURE_NAMES)}
    for name in ("hits", "monitors", "readings", "steps", "moves"):
        out[name] = int(out[name])
    out["end_reason"] = END_REASONS[int(row[kernel.M_END_REASON])]
    return out


_EVA_OPS = (Op.MONITOR, Op.IF_STOP, Op.LOOP_EVA, Op.ENABLE, Op.DISABLE)
_COUNT_OPS = (Op.LOOP_TIMES, Op.LOOP_EVA)


def _events(rows: np.ndarray, canon: np.ndarray, texts: list[str]) -> list[dict[str, object]]:
    """The recorded commands of one trial as dicts, column by column (a report traces a million)."""
    ints = rows[:, [kernel.T_STEP, kernel.T_SEGMENT, kernel.T_PC, kernel.T_OP, kernel.T_HEADING, kernel.T_HITS]]
    ints = ints.astype(np.int64).tolist()
    floats = rows[:, [kernel.T_X, kernel.T_Y, kernel.T_ENERGY, kernel.T_VALUE]].tolist()
    events = []
    for (step, segment, pc, op, heading, hits), (x, y, energy, value) in zip(ints, floats, strict=True):
        op = Op(op)
        event: dict[str, object] = {
            "step": step,
            "segment": "main" if segment == kernel.SEGMENT_MAIN else f"EVA {segment} handler",
            "pc": pc,
            "op": OP_KEYWORD[op],
            "command": texts[pc],
            "x": x,
            "y": y,
            "heading": heading,
            "energy": energy,
            "hits": hits,
        }
        if op in _EVA_OPS:
            event["eva"] = int(canon[pc, 1])
        if not math.isnan(value):
            event["value"] = int(value) if op in _COUNT_OPS else value
        events.append(event)
    return events


__all__ = [
    "DEFAULT_LANGUAGE",
    "END_REASONS",
    "MEASURE_NAMES",
    "Evaluation",
    "TrialTrace",
    "as_batch",
    "evaluate",
    "mean_fitness",
    "outcomes",
    "thread_count",
    "trace",
]
