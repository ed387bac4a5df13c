"""What Atkin & Cohen (1993) reported, to set beside our results (SPEC §8; OCR-uncertain cells)."""

from __future__ import annotations

#: Table 1: the best program's strategy per (w, distance range).
TABLE_1: dict[tuple[float, tuple[float, float]], str] = {
    (0.0, (1.0, 4.0)): "PR² (monitors once)",
    (0.2, (1.0, 4.0)): "PR(c≈.4)",
    (1.0, (1.0, 4.0)): "PR², passes beside, monitors once",
    (3.0, (1.0, 4.0)): "check, passes beside, monitors once",
    (5.0, (1.0, 4.0)): "PR(c≈.2), monitors once",
    (0.0, (2.0, 10.0)): "PR²",
    (0.2, (2.0, 10.0)): "DPR",
    (1.0, (2.0, 10.0)): "PR(c)",
    (3.0, (2.0, 10.0)): "no monitoring, passes beside",
    (5.0, (2.0, 10.0)): "no monitoring, passes beside",
    (0.0, (15.0, 18.0)): "DPR",
    (0.2, (15.0, 18.0)): "PR(c≈.4)",
    (1.0, (15.0, 18.0)): "DPR, passes beside, monitors once",
    (3.0, (15.0, 18.0)): "DPR",
    (5.0, (15.0, 18.0)): "DPR",
}

#: Families named in each Table 1 entry (for "same family" comparisons).
TABLE_1_FAMILIES: dict[tuple[float, tuple[float, float]], set[str]] = {
    key: {
        family
        for family, marker in (("PR²", "PR²"), ("DPR", "DPR"), ("PR", "PR("), ("check", "check"),
                               ("passes beside", "passes beside"), ("monitors once", "monitors once"),
                               ("no monitoring", "no monitoring"), ("periodic", "periodic"))
        if marker in text
    }
    for key, text in TABLE_1.items()
}

ANOVA = "both main effects p < .0001, no interaction"
FITNESS = "best programs about 1205–1288 in a typical cell, about 1000 for doing nothing"
