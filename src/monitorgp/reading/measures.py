"""The paper's measures of a program's behaviour on a set of trials (docs/spec.md §7).

These are first, simple definitions computed from per-trial results:

* ``fitness``: mean fitness;
* ``monitor_cost``: mean energy spent on MONITOR per trial;
* ``pr_share``: share of the distance travelled inside a ``LOOP EVA 3 TIMES`` whose count came
  from a reading (Σ pr_distance / Σ distance_travelled);
* ``pr_constant``: distance moved under such loops per unit of reading
  (Σ pr_distance / Σ ⌊reading⌋ over the readings those moves followed): c for PR(c).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any


def trial_measures(trials: Sequence[dict[str, Any]]) -> dict[str, float]:
    count = len(trials)
    if count == 0:
        raise ValueError("no trials to measure")

    def total(name: str) -> float:
        return float(sum(t[name] for t in trials))

    travelled = total("distance_travelled")
    units = total("pr_units")
    return {
        "trials": count,
        "fitness": total("fitness") / count,
        "final_distance": total("final_distance") / count,
        "hits": total("hits") / count,
        "readings": total("readings") / count,
        "monitor_cost": total("monitor_cost") / count,
        "energy": total("energy") / count,
        "pr_share": total("pr_distance") / travelled if travelled > 0 else 0.0,
        "pr_constant": total("pr_distance") / units if units > 0 else math.nan,
    }
