"""The experiment runner: every (cell, seed) run, in resumable pieces, on any executor.

A run advances in chunks that end on checkpoint generations. A chunk is a pure task —
:func:`run_chunk` takes a run specification and a state and returns the next state, the logbook
rows and, when the run ends, its best program and retest — so it can run in this process, in a
local process pool or on a Dask cluster. Only this coordinating process writes the store: each
chunk's rows and checkpoint in one transaction, each finished run's result in another. Killed at
any moment and started again, the runner skips finished runs and continues the others from their
checkpoints; the stored results are the same as those of an uninterrupted run.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ..evolve import GAState, LogRow
from ..language import format_program
from .design import Cell, Experiment
from .runs import RunSpec, advance, retest, until_next_checkpoint
from .store import Store


@dataclass(frozen=True)
class ChunkResult:
    state: bytes  # GAState.to_bytes()
    rows: list[LogRow]
    stop_reason: str | None
    best_program: str | None = None
    retest: list[dict[str, Any]] | None = None
    seconds: float = 0.0


def run_chunk(spec: RunSpec, state: bytes | None, generations: int) -> ChunkResult:
    """Advance one run by ``generations`` (single-threaded: the workers are the parallelism)."""
    started = time.perf_counter()
    result = advance(spec, GAState.from_bytes(state) if state is not None else None, generations, threads=1)
    finished = result.stop_reason is not None
    best = result.state.best_genome
    return ChunkResult(
        state=result.state.to_bytes(),
        rows=result.logbook,
        stop_reason=result.stop_reason,
        best_program=format_program(best, spec.sim.language) if finished else None,
        retest=retest(spec, best) if finished else None,
        seconds=time.perf_counter() - started,
    )


@dataclass
class RunSlot:
    """A run the runner is responsible for, and where it stands."""

    cell: int
    replicate: int
    run_id: int
    spec: RunSpec
    state: GAState | None = None
    encoded: bytes | None = None  # state.to_bytes(), as the last chunk returned it
    best_so_far: float | None = None
    finished: bool = False


@dataclass(frozen=True)
class SideTask:
    """Other work that shares the workers with the runs, such as a cell's yardsticks:
    ``fn(*args)`` runs on a worker, ``on_done(result)`` here (the only place that writes the
    store). It is queued after the runs of paths as long as ``distance``, so the longest work
    starts first and no worker idles while another finishes the grid alone."""

    fn: Callable[..., Any]
    args: tuple
    on_done: Callable[[Any], None]
    distance: float


def warm_up(part: str) -> None:
    """Compile (or load from numba's cache) one part of the compiled code, on tiny inputs.

    On a fresh install every worker would otherwise compile everything it meets, all at the same
    time; given first, one worker compiles the evaluator while another compiles the variation
    operators (and, with yardsticks, the Bayes policy), each writes numba's cache, and each
    loads the other's part from it. With a warm cache a part takes a fraction of a second.
    The tracer (the evaluator compiled to record every command, which the runs never need and a
    report does) is its own part: ``reproduce`` gives it to the workers last, where a worker would
    otherwise wait for the last run to end.
    """
    import numpy as np

    from ..evolve import warm_up as warm_up_operators
    from ..language import behaviour_keys, random_batch
    from ..sim import Condition, evaluate, trace

    batch = random_batch(np.random.default_rng(0), 2, 5)
    if part == "evaluator":
        evaluate(batch, Condition(0.5, (1.0, 2.0)).trials(0, 1), threads=1)
    elif part == "tracer":
        trace(batch.genome(0), Condition(0.5, (1.0, 2.0)).trials(0, 1))
    elif part == "variation":
        warm_up_operators()
        behaviour_keys(batch)
    else:
        raise ValueError(f"unknown part {part!r}")


def warm_up_tasks(parts: tuple[str, ...] = ("evaluator", "variation")) -> list[SideTask]:
    """Warm-ups as side tasks queued before everything else (see :func:`warm_up`)."""
    return [SideTask(warm_up, (part,), _ignore, float("inf")) for part in parts]


def tracer_warm_up() -> SideTask:
    """The tracer's warm-up (see :func:`warm_up`) as a side task queued after everything else."""
    return SideTask(warm_up, ("tracer",), _ignore, float("-inf"))


def _ignore(_result: Any) -> None:
    pass


@dataclass
class Progress:
    """What the runner reports after each chunk: counts, per-cell bests, timing."""

    total: int
    done: int = 0
    in_flight: int = 0
    started: float = field(default_factory=time.perf_counter)
    done_at_start: int = 0
    cell_best: dict[int, float] = field(default_factory=dict)
    cell_test: dict[int, float] = field(default_factory=dict)
    seconds_per_run: list[float] = field(default_factory=list)

    def eta_seconds(self, workers: int) -> float | None:
        """Remaining runs × mean run time / workers (None until a run has finished here)."""
        if not self.seconds_per_run:
            return None
        mean = sum(self.seconds_per_run) / len(self.seconds_per_run)
        return (self.total - self.done) * mean / max(1, workers)

    def note_best(self, cell: int, value: float | None) -> None:
        if value is not None and value > self.cell_best.get(cell, float("-inf")):
            self.cell_best[cell] = value


def run_experiment(
    store: Store,
    experiment: Experiment,
    executor,
    checkpoint_every: int = 10,
    on_progress: Callable[[Progress], None] | None = None,
    side_tasks: Callable[[int], list[SideTask]] | None = None,
) -> int:
    """Run (or finish) every run of ``experiment``; returns its id in the store.

    ``side_tasks(experiment_id)``, if given, lists other work to run on the same workers.
    """
    if checkpoint_every < 1:
        raise ValueError("checkpoint_every must be at least 1")
    runs = experiment.runs()
    experiment_id = store.register_experiment(
        experiment.definition(), experiment.description,
        [(cell.index, replicate, spec.definition()) for cell, replicate, spec in runs],
    )
    progress = Progress(total=len(runs))
    best_test: dict[int, tuple[float, float]] = {}
    slots = _resume(store, experiment_id, runs, progress, best_test)
    progress.done_at_start = progress.done
    sides = side_tasks(experiment_id) if side_tasks is not None else []
    if slots and executor.workers > 1:
        sides = warm_up_tasks() + sides
    queue = _longest_first(slots, sides)
    _Scheduler(store, executor, checkpoint_every, progress, best_test, on_progress, queue).run()
    return experiment_id


def _resume(store: Store, experiment_id: int, runs: list[tuple[Cell, int, RunSpec]], progress: Progress,
            best_test: dict[int, tuple[float, float]]) -> list[RunSlot]:
    """The runs of the experiment still to do, each from its checkpoint (or from the start);
    the finished ones are counted in ``progress`` instead."""
    specs = {(cell.index, replicate): spec for cell, replicate, spec in runs}
    slots = []
    for cell, replicate, record in store.experiment_runs(experiment_id):
        if record.finished:
            progress.done += 1
            progress.note_best(cell, record.best_fitness)
            _note_test(best_test, progress, cell, record.picking_fitness, record.test_fitness)
            continue
        state = store.checkpoint(record.id)
        store.discard_after(record.id, state.generation if state is not None else -1)
        slot = RunSlot(cell, replicate, record.id, specs[(cell, replicate)], state)
        if state is not None:
            progress.note_best(cell, state.best_fitness)
        slots.append(slot)
    return slots


def _longest_first(slots: list[RunSlot], sides: list[SideTask]) -> deque[RunSlot | SideTask]:
    """All the work in the order it is started: by path length, longest first; at equal length
    runs before side tasks, runs by cell and replicate, side tasks in the order given."""
    # Longest first: runs on long paths take the longest (long programs, many MOVEs), and a long run
    # started last would leave the other workers idle at the end. Results do not depend on order.
    order = sorted([((-s.spec.condition.distance[1], 0, s.cell, s.replicate), s) for s in slots]
                   + [((-t.distance, 1, i, 0), t) for i, t in enumerate(sides)], key=lambda item: item[0])
    return deque(item for _, item in order)


class _Scheduler:
    """Keeps the workers busy with the queued work and writes each result to the store as it
    arrives: a run's chunk (and the run's next chunk goes to the worker), a finished run, or a
    side task's result."""

    def __init__(self, store: Store, executor, checkpoint_every: int, progress: Progress,
                 best_test: dict[int, tuple[float, float]], on_progress: Callable[[Progress], None] | None,
                 queue: deque[RunSlot | SideTask]):
        self.store = store
        self.executor = executor
        self.checkpoint_every = checkpoint_every
        self.progress = progress
        self.best_test = best_test
        self.on_progress = on_progress
        self.queue = queue
        self.in_flight: dict[Any, RunSlot | SideTask] = {}  # by future
        self.run_started: dict[int, float] = {}  # by run id: when its first chunk here was launched

    def run(self) -> None:
        """Do all the queued work; whatever is still in flight when this stops (an error, an
        interrupt) is cancelled."""
        try:
            while self.queue and len(self.in_flight) < self.executor.workers:
                self._launch_next()
            self._report()
            while self.in_flight:
                for future in self.executor.wait_first(list(self.in_flight)):
                    item = self.in_flight.pop(future)
                    if isinstance(item, SideTask):
                        item.on_done(future.result())
                        freed = True
                    else:
                        freed = self._chunk_done(item, future.result())
                    if freed and self.queue:
                        self._launch_next()
                self._report()
        finally:
            for future in self.in_flight:
                future.cancel()

    def _launch_next(self) -> None:
        item = self.queue.popleft()
        if isinstance(item, RunSlot):
            self.run_started[item.run_id] = time.perf_counter()
        self._launch(item)

    def _launch(self, item: RunSlot | SideTask) -> None:
        if isinstance(item, SideTask):
            self.in_flight[self.executor.submit(item.fn, *item.args)] = item
            return
        state = item.encoded if item.encoded is not None else item.state.to_bytes() if item.state is not None else None
        generations = until_next_checkpoint(item.state, self.checkpoint_every)
        self.in_flight[self.executor.submit(run_chunk, item.spec, state, generations)] = item

    def _chunk_done(self, slot: RunSlot, result: ChunkResult) -> bool:
        """Store a chunk's rows and checkpoint and launch the run's next chunk, or store the
        finished run's result. Returns whether the run finished (its worker is free)."""
        state = GAState.from_bytes(result.state)
        slot.state, slot.encoded = state, result.state
        self.progress.note_best(slot.cell, state.best_fitness)
        if result.stop_reason is None:
            self.store.save_progress(slot.run_id, result.rows, state, result.state)
            self._launch(slot)
            return False
        self.store.finish_run(slot.run_id, result.rows, state, result.stop_reason,
                              result.best_program, slot.spec.test_seed, result.retest)
        record = self.store.run_by_id(slot.run_id)
        _note_test(self.best_test, self.progress, slot.cell, record.picking_fitness, record.test_fitness)
        self.progress.done += 1
        self.progress.seconds_per_run.append(time.perf_counter() - self.run_started.pop(slot.run_id))
        return True

    def _report(self) -> None:
        self.progress.in_flight = len(self.in_flight)
        if self.on_progress is not None:
            self.on_progress(self.progress)


def _note_test(best_test: dict[int, tuple[float, float]], progress: Progress, cell: int,
               train: float | None, test: float | None) -> None:
    """Keep, per cell, the test fitness of the run the cell picks (by ``train``: its picking
    fitness, experiment.pick_best_run)."""
    if train is None or test is None:
        return
    if cell not in best_test or train > best_test[cell][0]:
        best_test[cell] = (train, test)
        progress.cell_test[cell] = test
