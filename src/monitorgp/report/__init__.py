"""The report: statistics, figures, the study's HTML page and Markdown summary, and export.

* :mod:`.study` — the study report: ``analyse_study`` gathers everything it shows (summaries,
  strategy readings, statistics, yardsticks, margins, the atlas); ``write_report`` writes one
  self-contained HTML page, a Markdown summary and every figure;
* :mod:`.stats` — the two-way ANOVA of test fitness and the paper's hypotheses;
* :mod:`.figures` and :mod:`.trajectories` — the study's figures (PNG) and trajectory plots;
* :mod:`.atlas` — the strategy atlas drawn: its maps and transfer matrix (PNG), tables (CSV), its
  reading as Markdown (``write_atlas``) and its section of the study report's page;
* :mod:`.export` — a store's tables as CSV or Parquet.

The report shows what ``monitorgp.studies`` and ``monitorgp.reading`` compute; neither of those
imports it. Importing this package selects matplotlib's file-only backend (Agg).
"""

from .atlas import (
    atlas_html,
    evolution_figure,
    phase_figure,
    transfer_figure,
    write_atlas,
    write_atlas_figures,
)
from .export import export_tables, tables
from .stats import Anova, AnovaRow, Hypothesis, hypotheses, read_anova, two_way_anova
from .study import (
    StudyAnalysis,
    agreement_text,
    analyse_study,
    cell_agreement,
    family_counts,
    write_figures,
    write_html,
    write_markdown,
    write_report,
)
from .trajectories import draw_trial, plot_trials

__all__ = [
    "Anova",
    "AnovaRow",
    "Hypothesis",
    "StudyAnalysis",
    "agreement_text",
    "analyse_study",
    "atlas_html",
    "cell_agreement",
    "draw_trial",
    "evolution_figure",
    "export_tables",
    "family_counts",
    "hypotheses",
    "phase_figure",
    "plot_trials",
    "read_anova",
    "tables",
    "transfer_figure",
    "two_way_anova",
    "write_atlas",
    "write_atlas_figures",
    "write_figures",
    "write_html",
    "write_markdown",
    "write_report",
]
