"""Reading programs: what one program does, from its text and from its traces.

* :mod:`.program` — the effective program (dead code removed; ``describe``, ``simplify``,
  ``liveness``) and which moves depend on a reading (``move_dependence``);
* :mod:`.strategy` — the strategy reader: which monitoring strategy a program uses, read from what
  it does on a set of trials (``read_strategy`` → ``StrategyReading``; its labels are ``FAMILIES``);
* :mod:`.measures` — the paper's measures of behaviour over a set of trials (``trial_measures``).

Nothing here reads a results store: questions over stored results are ``monitorgp.studies``,
and the report that shows them is ``monitorgp.report``. Both build on this package, never the
other way round.
"""

from .measures import trial_measures
from .program import (
    Command,
    Liveness,
    MoveDependence,
    ProgramAnalysis,
    describe,
    liveness,
    move_dependence,
    simplify,
)
from .strategy import FAMILIES, Label, StrategyReading, movement_law, read_strategy

__all__ = [
    "FAMILIES",
    "Command",
    "Label",
    "Liveness",
    "MoveDependence",
    "ProgramAnalysis",
    "StrategyReading",
    "describe",
    "liveness",
    "move_dependence",
    "movement_law",
    "read_strategy",
    "simplify",
    "trial_measures",
]
