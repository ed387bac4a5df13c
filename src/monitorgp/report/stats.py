"""Statistics of an experiment: the two-way ANOVA of test fitness and the paper's hypotheses."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats


@dataclass(frozen=True)
class AnovaRow:
    effect: str
    df: float
    sum_sq: float
    mean_sq: float
    F: float | None
    p: float | None
    eta_sq: float  # SS_effect / SS_total
    partial_eta_sq: float | None  # SS_effect / (SS_effect + SS_residual)


@dataclass(frozen=True)
class Anova:
    rows: list[AnovaRow]
    observations: int
    model: str  # "noise × distance" or "noise + distance" (no replication to test the interaction)
    reading: str

    def row(self, effect: str) -> AnovaRow:
        return next(r for r in self.rows if r.effect == effect)


EFFECT_NAMES = {"C(noise)": "noise", "C(distance)": "distance", "C(noise):C(distance)": "noise × distance",
                "Residual": "residual"}


def two_way_anova(frame: pd.DataFrame) -> Anova:
    """Type II two-way ANOVA of ``fitness`` on the factors ``noise`` and ``distance``.

    ``frame`` has one row per run (its best program's test fitness). With a single observation
    per cell the interaction cannot be separated from the error and the additive model is used.
    """
    import statsmodels.formula.api as smf
    from statsmodels.stats.anova import anova_lm

    data = frame[["fitness", "noise", "distance"]].dropna()
    if data["noise"].nunique() < 2 or data["distance"].nunique() < 2:
        raise ValueError("a two-way ANOVA needs at least two noise levels and two distance ranges")
    replicated = data.groupby(["noise", "distance"]).size().min() >= 2
    formula = "fitness ~ C(noise) * C(distance)" if replicated else "fitness ~ C(noise) + C(distance)"
    model = smf.ols(formula, data=data).fit()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table = anova_lm(model, typ=2)
    total = float(((data["fitness"] - data["fitness"].mean()) ** 2).sum())
    residual_ss = float(table.loc["Residual", "sum_sq"])
    rows = []
    for name, values in table.iterrows():
        ss, df = float(values["sum_sq"]), float(values["df"])
        is_residual = name == "Residual"
        F = None if is_residual or math.isnan(values["F"]) else float(values["F"])
        p = None if is_residual or math.isnan(values["PR(>F)"]) else float(values["PR(>F)"])
        rows.append(AnovaRow(EFFECT_NAMES.get(name, name), df, ss, ss / df if df else math.nan, F, p,
                             ss / total if total > 0 else math.nan,
                             None if is_residual else (ss / (ss + residual_ss) if ss + residual_ss > 0 else math.nan)))
    anova = Anova(rows, len(data), "noise × distance" if replicated else "noise + distance", "")
    return Anova(rows, len(data), anova.model, read_anova(anova, data))


def _p_text(p: float | None) -> str:
    if p is None:
        return "p n/a"
    return "p < .0001" if p < 1e-4 else f"p = {p:.3g}"


def _trend(data: pd.DataFrame, factor: str) -> str:
    means = data.groupby(factor)["fitness"].mean().sort_index()
    values = means.to_numpy()
    if len(values) < 2:
        return ""
    rho = stats.spearmanr(np.arange(len(values)), values).statistic
    if rho <= -0.8:
        return "falls as it grows"
    if rho >= 0.8:
        return "rises as it grows"
    return "does not change monotonically with it"


def read_anova(anova: Anova, data: pd.DataFrame) -> str:
    """A plain-language reading of the ANOVA (significance at the 5% level)."""
    sentences = []
    for effect, factor in (("noise", "noise"), ("distance", "distance")):
        row = anova.row(effect)
        label = "the noise level" if factor == "noise" else "the distance range"
        f_text = f"F({row.df:.0f}, {anova.row('residual').df:.0f}) = {row.F:.2f}, {_p_text(row.p)}"
        size = f"partial η² = {row.partial_eta_sq:.2f}"
        if row.p is not None and row.p < 0.05:
            sentences.append(f"Test fitness depends on {label} ({f_text}, {size}): it {_trend(data, factor)}.")
        else:
            sentences.append(f"No significant effect of {label} was found ({f_text}, {size}).")
    if anova.model == "noise × distance":
        row = anova.row("noise × distance")
        f_text = f"F({row.df:.0f}, {anova.row('residual').df:.0f}) = {row.F:.2f}, {_p_text(row.p)}"
        if row.p is not None and row.p < 0.05:
            sentences.append(f"The effect of noise differs between distance ranges (an interaction: {f_text}).")
        else:
            sentences.append(f"There is no significant interaction ({f_text}): the effects add up.")
    else:
        sentences.append("With one run per cell the interaction cannot be tested.")
    noise, distance = anova.row("noise"), anova.row("distance")
    if noise.sum_sq > 0 and distance.sum_sq > 0:
        larger = "distance" if distance.sum_sq > noise.sum_sq else "noise"
        sentences.append(f"The {larger} has the larger effect (η² {max(noise.eta_sq, distance.eta_sq):.2f} "
                         f"against {min(noise.eta_sq, distance.eta_sq):.2f}).")
    return " ".join(sentences)


# ----------------------------------------------------------------------------- hypotheses


@dataclass(frozen=True)
class Hypothesis:
    number: int
    statement: str
    verdict: str  # "confirmed", "partly confirmed", "weakly confirmed", "not confirmed", "undecided"
    evidence: str
    paper: str
    details: dict[str, Any] = field(default_factory=dict)


PAPER_VERDICTS = {
    1: "found only for short paths",
    2: "confirmed weakly",
    3: "not confirmed",
}


def hypotheses(runs: Sequence[dict[str, Any]]) -> list[Hypothesis]:
    """Judge the paper's three hypotheses from every run's best program.

    Each run is a dict with ``noise``, ``distance`` ((lo, hi)), ``families`` (strategy families
    of its best program), ``pr_constant`` and ``pr_share`` (from its retest).
    """
    return [_hypothesis_1(runs), _hypothesis_2(runs), _hypothesis_3(runs)]


def _ranges(runs):
    return sorted({tuple(r["distance"]) for r in runs})


def _hypothesis_1(runs) -> Hypothesis:
    statement = "Without sensor noise (w = 0) the robot monitors once."
    zero = [r for r in runs if r["noise"] == 0]
    if not zero:
        return Hypothesis(1, statement, "undecided", "The experiment has no w = 0 cell.", PAPER_VERDICTS[1])
    shares = {}
    for rng in _ranges(zero):
        cell = [r for r in zero if tuple(r["distance"]) == rng]
        shares[rng] = sum("monitors once" in r["families"] for r in cell) / len(cell)
    held = [rng for rng, share in shares.items() if share >= 0.5]
    evidence = "; ".join(f"{lo:g}–{hi:g}: {100 * s:.0f}% of runs" for (lo, hi), s in shares.items())
    evidence = f"Share of w = 0 runs whose best program monitors once — {evidence}."
    ordered = sorted(shares)
    if len(held) == len(shares):
        verdict = "confirmed"
    elif held and ordered[0] in held and ordered[-1] not in held:
        verdict = "confirmed for short paths only"
    elif held:
        verdict = "partly confirmed"
    else:
        verdict = "not confirmed"
    return Hypothesis(1, statement, verdict, evidence, PAPER_VERDICTS[1], {"shares": {f"{a:g}-{b:g}": s for (a, b), s in shares.items()}})


def _hypothesis_2(runs) -> Hypothesis:
    statement = "The proportional-reduction constant falls as the noise grows."
    pr = [r for r in runs if r.get("pr_share", 0) >= 0.25 and r.get("pr_constant") is not None
          and not math.isnan(r["pr_constant"])]
    levels = sorted({r["noise"] for r in pr})
    if len(pr) < 4 or len(levels) < 2:
        return Hypothesis(2, statement, "undecided",
                          f"Only {len(pr)} runs move a quarter or more of their distance under PR "
                          f"(at {len(levels)} noise level(s)): too few to see a trend.", PAPER_VERDICTS[2])
    rho, p = stats.spearmanr([r["noise"] for r in pr], [r["pr_constant"] for r in pr])
    means = {w: float(np.mean([r["pr_constant"] for r in pr if r["noise"] == w])) for w in levels}
    mean_text = ", ".join(f"w = {w:g}: {c:.2f}" for w, c in means.items())
    evidence = (f"{len(pr)} runs move a quarter or more of their distance under PR; mean PR constant {mean_text}; "
                f"Spearman ρ(w, c) = {rho:.2f}, {_p_text(p)}.")
    if rho < 0 and p < 0.05:
        verdict = "confirmed"
    elif rho < 0:
        verdict = "weakly confirmed"
    else:
        verdict = "not confirmed"
    return Hypothesis(2, statement, verdict, evidence, PAPER_VERDICTS[2], {"rho": float(rho), "p": float(p), "means": means})


def _hypothesis_3(runs) -> Hypothesis:
    statement = "Periodic monitoring becomes likelier as the noise grows and the distance shrinks."
    periodic = [("periodic" in r["families"]) for r in runs]
    count = sum(periodic)
    if count == 0:
        return Hypothesis(3, statement, "not confirmed",
                          f"No run's best program (of {len(runs)}) monitors periodically.", PAPER_VERDICTS[3])
    noise = [r["noise"] for r in runs]
    distance = [sum(r["distance"]) / 2 for r in runs]
    rho_w, p_w = stats.spearmanr(noise, periodic) if len(set(noise)) > 1 else (math.nan, math.nan)
    rho_d, p_d = stats.spearmanr(distance, periodic) if len(set(distance)) > 1 else (math.nan, math.nan)
    evidence = (f"{count} of {len(runs)} runs' best programs monitor periodically; Spearman ρ with w = "
                f"{rho_w:.2f} ({_p_text(p_w)}), with the distance = {rho_d:.2f} ({_p_text(p_d)}).")
    with_noise = rho_w > 0 and p_w < 0.05
    with_distance = rho_d < 0 and p_d < 0.05
    verdict = "confirmed" if with_noise and with_distance else "partly confirmed" if with_noise or with_distance else "not confirmed"
    return Hypothesis(3, statement, verdict, evidence, PAPER_VERDICTS[3],
                      {"count": count, "rho_noise": float(rho_w), "rho_distance": float(rho_d)})
