"""Studies: questions asked of stored results, each answered in numbers and words.

* :mod:`.summary` — per-cell summaries of an experiment (``summarize``, ``select_experiment``);
* :mod:`.paper` — what Atkin & Cohen (1993) reported, and the one rule by which a strategy
  *agrees* with a cell of their Table 1 (a public module: ``paper.agrees``, ``paper.TABLE_1``, …);
* :mod:`.margin` — does evolution reach the best known strategy? Shares of each cell's margin;
* :mod:`.judged` — the criterion judged on fresh pairs against the best program known for each
  cell (tuned baselines and every stored run), with standard errors and the honesty of the
  picking fitness (``judge_cells``, ``judged_verdict``);
* :mod:`.model_selection` — which candidate model's optimum agrees best with the paper (a public
  module: ``model_selection.select``, ``model_selection.markdown``, …);
* :mod:`.calibration` — does a GA setting find the monitoring strategies? (``judge``);
* :mod:`.atlas` — reading the strategy atlas ``monitorgp.atlas`` stored: maps of the optimum,
  evolution on a subgrid, the transfer matrix, rules and summary lines (``read_atlas``).

Studies read programs with ``monitorgp.reading``; their tables, figures and pages are drawn by
``monitorgp.report``, which this package never imports.
"""

from . import model_selection, paper
from .atlas import (
    AtlasReading,
    EvolvedPoint,
    PhasePoint,
    Rule,
    Transfer,
    find_rules,
    read_atlas,
    stored_design,
    summary_lines,
    transfer_sentence,
)
from .calibration import CellVerdict, RunVerdict, blind_share_within, judge, verdict_rows
from .judged import JudgedCell, judge_cells, judged_verdict, judging_seed
from .margin import (
    BEST_TARGET,
    JUDGING_PAIRS,
    MEDIAN_TARGET,
    CellMargin,
    cell_margins,
    share_of_margin,
    verdict,
)
from .summary import CellSummary, select_experiment, summarize, summary_rows

__all__ = [
    "BEST_TARGET",
    "JUDGING_PAIRS",
    "MEDIAN_TARGET",
    "AtlasReading",
    "CellMargin",
    "CellSummary",
    "CellVerdict",
    "JudgedCell",
    "judge_cells",
    "judged_verdict",
    "judging_seed",
    "EvolvedPoint",
    "PhasePoint",
    "Rule",
    "RunVerdict",
    "Transfer",
    "blind_share_within",
    "cell_margins",
    "find_rules",
    "judge",
    "model_selection",
    "paper",
    "read_atlas",
    "select_experiment",
    "share_of_margin",
    "stored_design",
    "summarize",
    "summary_lines",
    "summary_rows",
    "transfer_sentence",
    "verdict",
    "verdict_rows",
]
