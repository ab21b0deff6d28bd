"""Calibration of the world model's P(match): (prediction, truth) pairs, the reliability table and the ECE.

A prediction is one (object, EOI) pair of the world model at the end of a mission: P(match)
(`WorldModel.match`) against the truth "the object is within 5 m of the EOI's true car" (the mission's
scoring rule, 3D distance). ECE: `BINS` equal-width bins of P(match), |mean predicted - observed
frequency| weighted by the bin's count.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mission.schema import Scenario
from mission.scoring import MATCH_RADIUS_M
from mission.world import ResolvedWorld
from worldmodel import WorldModel

BINS = 10


def match_pairs(wm: WorldModel, scenario: Scenario, world: ResolvedWorld) -> list[tuple[float, bool]]:
    """(P(match), truth) for every (object, EOI) pair of the world model."""
    centres = {e.id: world.car(scenario.truth[e.id]).centre for e in scenario.mission.eois}
    out = []
    for obj in wm.objects.values():
        for eoi, c in centres.items():
            p = wm.match(obj, eoi)[0]
            out.append((float(p), math.dist(tuple(float(v) for v in obj.position), c) <= MATCH_RADIUS_M))
    return out


def reliability(preds: list[tuple[float, bool]], bins: int = BINS) -> tuple[list[dict[str, Any]], float]:
    """Per equal-width bin: range, mean predicted, observed frequency, count; and the ECE (NaN without pairs)."""
    if not preds:
        return [{"lo": b / bins, "hi": (b + 1) / bins, "mean_p": None, "freq": None, "n": 0} for b in range(bins)], \
            float("nan")
    p = np.array([x for x, _ in preds], dtype=np.float64)
    y = np.array([t for _, t in preds], dtype=np.float64)
    idx = np.minimum((p * bins).astype(int), bins - 1)
    rows, ece = [], 0.0
    for b in range(bins):
        sel = idx == b
        n = int(sel.sum())
        mp = float(p[sel].mean()) if n else None
        fr = float(y[sel].mean()) if n else None
        if n:
            ece += n / len(p) * abs(mp - fr)  # type: ignore[operator]
        rows.append({"lo": b / bins, "hi": (b + 1) / bins, "mean_p": mp, "freq": fr, "n": n})
    return rows, float(ece)


def calibration_table(runs: list[dict[str, Any]], configs: list[str]) -> list[str]:
    """Markdown: per configuration, the ECE of P(match) over every (object, EOI) pair of its runs' world models
    at the end (`calibration` from eois.json), over the pairs with P >= 0.1, and the counts."""
    lines = ["Calibration of P(match) at the end of each mission, over every (object, EOI) pair of the runs "
             f"(truth: the object within {MATCH_RADIUS_M:g} m of the EOI's car; {BINS} equal-width bins; "
             "reliability.png):", "",
             "| config | pairs | true | ECE | pairs with P >= 0.1 | their ECE |", "|---|---|---|---|---|---|"]
    for c in configs:
        pairs = [x for r in runs if r["config_name"] == c for x in (r.get("calibration") or [])]
        if not pairs:
            continue
        doubt = [x for x in pairs if x[0] >= 0.1]
        lines.append(f"| {c} | {len(pairs)} | {sum(t for _, t in pairs)} | {reliability(pairs)[1]:.4f} | "
                     f"{len(doubt)} | " + (f"{reliability(doubt)[1]:.4f}" if doubt else "-") + " |")
    return lines
