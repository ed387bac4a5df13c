"""Does a search setting reach the best known strategy? Shares of each cell's margin.

Runs a grid (the paper's by default, or any noise levels and distance ranges: the settings must
work outside the paper's cells too) with the given GA overrides into a resumable store, computes
the cells' yardsticks beside the runs (cached in the store per condition and model), and prints
one JSON object:

* "cells" and "verdict": per cell the best run's and the median run's share of the margin (best
  tuned baseline − doing nothing) on the test pairs, and how many cells meet the test-pair criterion
  (monitorgp.studies.margin);
* "judged" and "judged_cells": the judged criterion, every program judged on 5000 fresh pairs
  against the best program known for the cell — its tuned baselines and every run stored in the
  same store for the same condition, under any setting (so run several settings into one store
  to compare them) — with standard errors, the honesty of the picking fitness and the trials
  simulated per run (monitorgp.studies.judged).

    python benchmarks/search.py --name calibrated --seeds 4
    python benchmarks/search.py --name unseen --set final_selection_unseen=true --noise 0.5,2 --distances 3-7,10-14
"""

from __future__ import annotations

import json

from calibrate import grid_arguments, run_grid
from monitorgp.experiment import Store
from monitorgp.studies.judged import judge_cells, judged_verdict
from monitorgp.studies.margin import cell_margins, verdict


def main() -> None:
    args, experiment = grid_arguments(__doc__.splitlines()[0], 4, "search.db", "0.0,0.2,1.0,3.0,5.0")

    def judged(store: Store, experiment_id: int) -> dict:
        margins = cell_margins(store, experiment_id, experiment)
        judged = judge_cells(store, experiment_id, experiment)
        return {"verdict": verdict(margins), "judged": judged_verdict(judged), "cells": [m.row() for m in margins],
                "judged_cells": [c.row() for c in judged]}

    print(json.dumps(run_grid(args, experiment, judged, with_yardsticks=True), indent=1))


if __name__ == "__main__":
    main()
