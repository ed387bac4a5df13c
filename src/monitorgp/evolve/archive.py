"""A quality-diversity archive: the best genome seen in each cell of a grid of behaviours.

MAP-Elites keeps, for every cell of a grid of behaviour descriptors, the fittest genome that ever
fell in it, and breeds from them. Cells are stepping stones: a program that couples a reading to
movement scores below the blind approach that leads early, but it is the best of *its* cell and
survives there until it improves. The descriptors are generic measures of sensing and acting —
they name no strategy:

* the mean number of range readings per trial: 0, 1, 2, 3–4, 5–8, more (6 classes);
* the share of the distance travelled that was moved by a reading (inside a ``LOOP EVA 3`` whose
  count came from a reading): none, up to a quarter, a half, three quarters, more (5 classes);
* whether at least half the trials end by a STOP (2 classes).

The archive is part of the search state (plain arrays, resumed exactly); updating it draws nothing.
A small grid of our own beats the ``ribs`` package here: its archives keep solutions as float
vectors and its state as Python objects, while ours must live in the GA's checkpoint format
(no pickles) and be updated from the evaluator's measures without copying them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sim import kernel

READING_EDGES = np.array([0.5, 1.5, 2.5, 4.5, 8.5])
MOVED_EDGES = np.array([1e-9, 0.25, 0.5, 0.75])
CELLS = (len(READING_EDGES) + 1) * (len(MOVED_EDGES) + 1) * 2


#: The measures a behaviour cell is read from, in this order (:func:`cell_measures`).
CELL_MEASURES = np.array([kernel.M_READINGS, kernel.M_DISTANCE, kernel.M_PR_DISTANCE, kernel.M_END_REASON])


def cell_measures(measures: np.ndarray) -> np.ndarray:
    """(genomes, trials, 4): of a (genomes, trials, measures) evaluation, what its cells are read
    from — readings, distance, PR distance, end reason — a third of the bytes to carry along."""
    return measures[..., CELL_MEASURES]


def behaviour_cells(measures: np.ndarray) -> np.ndarray:
    """The archive cell of each genome from its (genomes, trials, measures) evaluation."""
    return cells_of(cell_measures(measures))


def cells_of(looks: np.ndarray) -> np.ndarray:
    """The archive cell of each genome from its :func:`cell_measures`."""
    readings = looks[..., 0].mean(axis=1)
    travelled = looks[..., 1].sum(axis=1)
    moved = looks[..., 2].sum(axis=1) / np.maximum(travelled, 1e-12)
    stopped = (looks[..., 3] == kernel.END_STOP).mean(axis=1) >= 0.5
    reading_class = np.searchsorted(READING_EDGES, readings, side="right")
    moved_class = np.searchsorted(MOVED_EDGES, moved, side="left")
    return ((reading_class * (len(MOVED_EDGES) + 1) + moved_class) * 2 + stopped).astype(np.int64)


@dataclass(frozen=True, eq=False)
class Archive:
    """The best genome of each cell (fitness −inf: the cell is empty)."""

    commands: np.ndarray  # (CELLS, length, 3)
    pointers: np.ndarray  # (CELLS, 3)
    fitness: np.ndarray  # (CELLS,)

    @classmethod
    def empty(cls, length: int) -> Archive:
        return cls(np.zeros((CELLS, length, 3), dtype=np.int64), np.zeros((CELLS, 3), dtype=np.int64),
                   np.full(CELLS, -np.inf))

    @property
    def filled(self) -> np.ndarray:
        return np.flatnonzero(np.isfinite(self.fitness))

    def update(self, commands: np.ndarray, pointers: np.ndarray, fitness: np.ndarray, cells: np.ndarray) -> Archive:
        """A new archive where each cell holds the better of its member and the population's best
        in it (the first in population order among equals; an equal newcomer does not replace)."""
        order = np.lexsort((np.arange(len(fitness)), -fitness, cells))  # by cell, best first, then index
        leaders = order[np.r_[True, cells[order][1:] != cells[order][:-1]]]
        better = leaders[fitness[leaders] > self.fitness[cells[leaders]]]
        if len(better) == 0:
            return self
        out = Archive(self.commands.copy(), self.pointers.copy(), self.fitness.copy())
        target = cells[better]
        out.commands[target], out.pointers[target], out.fitness[target] = commands[better], pointers[better], fitness[better]
        return out

    def draw(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """``count`` cells drawn uniformly, with replacement, among the filled ones."""
        filled = self.filled
        return filled[rng.integers(0, len(filled), size=count)]
