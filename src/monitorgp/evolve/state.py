"""The whole search state as one explicit value, its logbook rows, and their serialisation.

A :class:`GAState` holds everything the next generation depends on; the random stream of
generation g is derived from (seed, g) alone, so no generator state needs saving. A state
serialises to JSON plus raw little-endian array bytes (never pickle): a checkpoint read from a
foreign file can at worst be rejected, never run code.
"""

from __future__ import annotations

import json
import zlib
from dataclasses import asdict, dataclass, fields

import numpy as np

from ..language import Genome

STATE_FORMAT = 1


@dataclass(frozen=True, eq=False)
class GAState:
    """The population after ``generation`` and everything the search has learned so far."""

    generation: int
    commands: np.ndarray  # (population, length, 3) int64, canonical
    pointers: np.ndarray  # (population, 3) int64
    fitness: np.ndarray  # (population,) training fitness of each individual
    best_commands: np.ndarray  # best genome seen so far (by training fitness)
    best_pointers: np.ndarray
    best_fitness: float
    best_generation: int  # generation in which the best was found
    stagnation: int  # generations since the best last improved
    evaluations: int  # genome evaluations (each over all training pairs) so far
    # (population,) share of the training trials on which each individual moves by a range reading
    # (inside a LOOP EVA 3 whose count came from a reading): what the niche of
    # GAParams.reading_niche_fraction selects on. A checkpoint written before it existed reads
    # back as all zeros.
    reading_driven: np.ndarray | None = None
    # (population,) each individual's cell of the behaviour grid (evolve.archive), always kept;
    # and the archive, the best genome found in each cell: None when the GA keeps none
    # (archive_share 0).
    cells: np.ndarray | None = None
    archive_commands: np.ndarray | None = None
    archive_pointers: np.ndarray | None = None
    archive_fitness: np.ndarray | None = None
    # (population,) draws of training noise each member's fitness averages: kept only with
    # GAParams.fitness_memory (None: every fitness is one draw's).
    draws: np.ndarray | None = None
    # Genomes whose fitness on the fixed training trials is known, with it: with resampled noise
    # and GAParams.champion_cache, the champion pools of the last generations (the most recent
    # first), so that a pool member met again is not scored again. None: no cache kept.
    champion_commands: np.ndarray | None = None
    champion_pointers: np.ndarray | None = None
    champion_fitness: np.ndarray | None = None
    # With GAParams.confirmation_pairs: the last challenger that failed its confirmation, not
    # tried again (a champion persists for generations). None: none failed since the last best.
    rejected_commands: np.ndarray | None = None
    rejected_pointers: np.ndarray | None = None
    # Trials simulated so far: each scoring's genomes × the trials it was scored on, every scoring
    # counted (the cost no machine's speed changes). A checkpoint written before it existed
    # reads back as 0 and counts from there.
    trials: int = 0
    # Commands those trials executed, by the model's count (the passes the evaluator skips count
    # as run): a cost no machine and no version of the evaluator changes. None: the run began
    # from a checkpoint written before they were counted, so its count is unknown.
    executed_commands: int | None = None
    # The run's result scored on pairs the search never saw (GAParams.report_pairs): an honest
    # estimate of its fitness, by which a cell picks its best run. None: not measured.
    reported_fitness: float | None = None
    # Whether the final selection (GAParams.final_selection_pairs) has chosen the result: a
    # finished run resumed from its state does not choose again.
    selected: bool = False
    # Whether polishing (GAParams.polish_pairs) has tuned the result: a finished run resumed from
    # its state does not polish again.
    polished: bool = False

    def __post_init__(self) -> None:
        if self.reading_driven is None:
            object.__setattr__(self, "reading_driven", np.zeros(len(self.fitness)))
        if self.cells is None:  # a checkpoint from before the archive: cells unknown (no archive used them)
            object.__setattr__(self, "cells", np.zeros(len(self.fitness), dtype=np.int64))

    @property
    def best_genome(self) -> Genome:
        return Genome(self.best_commands, self.best_pointers)

    @property
    def archive(self):
        from .archive import Archive

        if self.archive_fitness is None:
            return None
        return Archive(self.archive_commands, self.archive_pointers, self.archive_fitness)

    _ARRAYS = ("commands", "pointers", "fitness", "best_commands", "best_pointers", "reading_driven", "cells",
               "archive_commands", "archive_pointers", "archive_fitness", "draws", "champion_commands", "champion_pointers",
               "champion_fitness", "rejected_commands", "rejected_pointers")
    _OPTIONAL = ("reading_driven", "cells", "archive_commands", "archive_pointers", "archive_fitness", "draws",
                 "champion_commands", "champion_pointers", "champion_fitness", "rejected_commands", "rejected_pointers")
    #: What checkpoints of removed levers (evolve.params.REMOVED_LEVERS) held: a scalar that must
    #: have its neutral value (shaping never ended), an array that must be absent (no lexicase).
    _REMOVED_SCALARS = {"shaping_ended": False}
    _REMOVED_ARRAYS = ("case_scores",)

    def to_bytes(self) -> bytes:
        """Self-describing bytes: a JSON header, then the zlib-compressed arrays."""
        arrays = {}
        payload = bytearray()
        for name in self._ARRAYS:
            if getattr(self, name) is None:  # an optional array the run does not keep
                continue
            array = np.ascontiguousarray(getattr(self, name))
            dtype = "<i8" if array.dtype.kind == "i" else "<f8"
            data = array.astype(dtype).tobytes()
            arrays[name] = {"dtype": dtype, "shape": list(array.shape), "offset": len(payload), "size": len(data)}
            payload += data
        header = {
            "format": STATE_FORMAT,
            "scalars": {f.name: getattr(self, f.name) for f in fields(self) if f.name not in self._ARRAYS},
            "arrays": arrays,
        }
        head = json.dumps(header, sort_keys=True).encode()
        # Level 3: a run writes a checkpoint every few generations, and level 6 took 4x the time
        # for a 20% smaller blob. Any level reads back the same.
        return len(head).to_bytes(4, "little") + head + zlib.compress(bytes(payload), 3)

    @classmethod
    def from_bytes(cls, data: bytes) -> GAState:
        """Inverse of :meth:`to_bytes`; raises ValueError on anything malformed."""
        try:
            size = int.from_bytes(data[:4], "little")
            header = json.loads(data[4 : 4 + size])
            if header.get("format") != STATE_FORMAT:
                raise ValueError(f"unknown checkpoint format {header.get('format')!r}")
            payload = zlib.decompress(data[4 + size :])
            values = dict(header["scalars"])
            for name, neutral in cls._REMOVED_SCALARS.items():
                if values.pop(name, neutral) != neutral:
                    raise ValueError(f"it holds {name}, a state of a removed lever")
            for name in cls._REMOVED_ARRAYS:
                if name in header["arrays"]:
                    raise ValueError(f"it holds {name}, a state of a removed lever")
            for name in cls._ARRAYS:
                if name in cls._OPTIONAL and name not in header["arrays"]:
                    continue
                spec = header["arrays"][name]
                if spec["dtype"] not in ("<i8", "<f8"):
                    raise ValueError(f"bad dtype {spec['dtype']!r}")
                chunk = payload[spec["offset"] : spec["offset"] + spec["size"]]
                values[name] = np.frombuffer(chunk, dtype=spec["dtype"]).reshape(spec["shape"]).copy()
            return cls(**values)
        except (KeyError, TypeError, ValueError, zlib.error, json.JSONDecodeError) as exc:
            raise ValueError(f"corrupt checkpoint: {exc}") from None


@dataclass(frozen=True)
class LogRow:
    """One generation of the logbook."""

    generation: int
    best: float  # best training fitness in this generation
    mean: float
    median: float
    best_so_far: float
    mutation_rate: float  # rates that produced this generation
    crossover_rate: float
    evaluations: int  # genomes evaluated in this generation (copies are not re-evaluated)
    total_evaluations: int
    stagnation: int
    seconds: float  # wall time of this generation

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)

    def deterministic(self) -> tuple:
        """Everything but the wall time: identical for identical runs."""
        d = self.as_dict()
        d.pop("seconds")
        return tuple(d.values())


LOG_FIELDS = tuple(f.name for f in fields(LogRow))
