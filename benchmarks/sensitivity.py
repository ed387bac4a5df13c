"""Model sensitivity: how the tuned strategy families rank in every cell under model variants.

For each model variant (SimParams overrides of the ``small-obstacle`` model, with which
docs/results-small-obstacle/sensitivity.md was made) and each cell of the paper grid, every baseline family of
``monitorgp.yardsticks.baselines`` is tuned on training pairs and scored on test pairs, with doing
nothing beside them. Superseded for choosing the model by ``monitorgp model-select``, which
counts the agreement with Table 1 by one rule, races close candidates on fresh pairs and keeps
every tuned cell in a store (docs/model.md, section 7).

    python benchmarks/sensitivity.py                       # the variants below, Markdown
    python benchmarks/sensitivity.py --variant monitor_cost=2 --variant step_length=0.05 --json
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace

from monitorgp import strategies
from monitorgp.config import parse_scalar
from monitorgp.sim import SMALL_OBSTACLE, TEST_STREAM, Condition, evaluate
from monitorgp.yardsticks.baselines import tune_all

NOISE = (0.0, 0.2, 1.0, 3.0, 5.0)
DISTANCES = ((1.0, 4.0), (2.0, 10.0), (15.0, 18.0))
VARIANTS = ("", "monitor_cost=2", "monitor_cost=20", "step_length=0.05", "obstacle_size=3", "turn_cost=5")


def variant_params(text: str):
    params = SMALL_OBSTACLE
    for item in filter(None, text.split(",")):
        key, _, value = item.partition("=")
        params = replace(params, **{key.strip(): parse_scalar(value.strip())})
    return params


def cell_figures(params, noise: float, distance: tuple[float, float], pairs: int, test_pairs: int) -> dict:
    condition = Condition(noise, distance)
    train = condition.trials(1, pairs, params)
    test = condition.trials(2, test_pairs, params, stream=TEST_STREAM)
    tuned = {b.family: round(b.test_fitness, 1) for b in tune_all(train, test, params, distance)}
    tuned["nothing"] = round(float(evaluate(strategies.load("nothing"), test, params).fitness[0]), 1)
    return tuned


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", action="append", default=None,
                        help="comma-separated FIELD=VALUE overrides of the model ('' = the default)")
    parser.add_argument("--pairs", type=int, default=150, help="training pairs per cell")
    parser.add_argument("--test-pairs", type=int, default=300, help="test pairs per cell")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = []
    for variant in args.variant if args.variant is not None else VARIANTS:
        params = variant_params(variant)
        for noise in NOISE:
            for distance in DISTANCES:
                figures = cell_figures(params, noise, distance, args.pairs, args.test_pairs)
                rows.append({"variant": variant or "default", "noise": noise,
                             "distance": f"{distance[0]:g}–{distance[1]:g}", **figures})
                if not args.json:
                    ranked = sorted((k for k in figures if k != "nothing"), key=lambda k: -figures[k])
                    print(f"| {variant or 'default'} | {noise:g} | {distance[0]:g}–{distance[1]:g} | "
                          + " | ".join(f"{k} {figures[k]:.0f}" for k in ranked[:3])
                          + f" | {figures['nothing']:.0f} |", flush=True)
    if args.json:
        print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
