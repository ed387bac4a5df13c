"""The strategy atlas: which strategy is best where, where evolution finds it, and how
each cell's winner transfers to the other cells.

``design`` says what an atlas is made of; ``compute`` fills a results store with it, resumably,
on any executor. Reading it (maps, rules, summary lines) is ``monitorgp.studies.atlas``; its figures,
tables and page section are ``monitorgp.report.atlas``.
"""

from .compute import AtlasProgress, find_experiment, run_atlas, transfer_sources, transfer_task
from .design import (
           ATLAS_NAMES,
           DESIGNS,
           FULL,
           QUICK,
           AtlasDesign,
           design_from_experiments,
           is_atlas_experiment,
           narrow_ranges,
)

__all__ = ["ATLAS_NAMES", "DESIGNS", "FULL", "QUICK", "AtlasDesign", "AtlasProgress", "design_from_experiments",
           "find_experiment", "is_atlas_experiment", "narrow_ranges", "run_atlas", "transfer_sources", "transfer_task"]
