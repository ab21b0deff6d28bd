"""The paper's Tables I-IV: each row's preset and the paper's numbers, and the side-by-side markdown of a bench.

The paper's rows map onto this toolkit's components as README's "Tables" section explains: YOLO-World and
GLIP + XVLM (no SoTA VFMs, zero-shot classifiers) are the `weak` perception, GroundingDINO + EfficientSAM +
linear-probed CLIP is CarNet (`default`), Fields2Cover is the lawnmower planner, ground-truth perception is
the `oracle`. The paper's numbers are copied from its tables (percent; search times in seconds).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from .bench_stats import METRICS, fmt_mean, mean_ci, paired_diffs

Run = dict[str, Any]


@dataclass(frozen=True)
class Row:
    """One row: what the paper calls it, the preset that builds it here, and the paper's figures by column."""

    label: str
    preset: str
    paper: tuple[float | None, ...]


@dataclass(frozen=True)
class Table:
    number: int
    title: str
    columns: tuple[str, ...]  # names of bench_stats.METRICS
    rows: tuple[Row, ...]

    @property
    def presets(self) -> list[str]:
        return [r.preset for r in self.rows]


_SEARCH = ("search 1", "search 2", "search 3", "search 4")

TABLES: dict[int, Table] = {t.number: t for t in (
    Table(1, "quantitative comparison with the baselines (planner x perception x world model)",
          ("F1 offline", "F1 online", "success", *_SEARCH), (
              Row("Fields2Cover, YOLO-World, no world model", "baseline",
                  (4.40, 11.40, 29.58, 78.30, 137.57, 179.79, 256.37)),
              Row("SNaC, YOLO-World, no world model", "baseline-snac",
                  (6.17, 8.24, 31.67, 74.02, 93.64, 96.93, 120.09)),
              Row("Fields2Cover, GRiD, no world model", "default-nowm-lawnmower",
                  (24.44, 29.07, 36.17, 66.78, 100.95, 162.81, 186.02)),
              Row("Fields2Cover, GRiD, world model", "neusis-lawnmower",
                  (30.56, 40.15, 36.32, 60.39, 134.13, 167.68, 165.92)),
              Row("SNaC, GRiD, no world model", "default-nowm-notrack",
                  (41.27, 50.29, 40.27, 51.72, 80.73, 133.57, 153.79)),
              Row("SNaC, GRiD, world model (NEUSIS)", "neusis",
                  (52.07, 54.12, 61.82, 61.25, 98.19, 138.98, 134.78)))),
    Table(2, "ablation of GRiD's perception (all with SNaC)",
          ("F1 offline", "F1 online", "precision offline", "precision online", "recall offline", "recall online"), (
              Row("no SoTA VFMs, zero-shot, no tracking, 2D bbox centre, no world model", "baseline-snac",
                  (5.39, 30.08, 5.79, 32.61, 5.08, 33.69)),
              Row("no SoTA VFMs, zero-shot, no tracking, 3D point cloud, no world model", "weak-nowm",
                  (25.28, 35.24, 28.72, 40.09, 23.21, 39.60)),
              Row("SoTA VFMs, zero-shot, no tracking, 3D point cloud, no world model", "neural-zeroshot-nowm",
                  (30.73, 40.12, 40.28, 57.92, 26.39, 39.92)),
              Row("SoTA VFMs, linear probing, no tracking, 3D point cloud, no world model", "default-nowm-notrack",
                  (41.27, 50.29, 45.28, 65.36, 38.75, 42.56)),
              Row("SoTA VFMs, linear probing, no tracking, 3D point cloud, world model", "default-notrack",
                  (49.29, 53.40, 57.58, 67.92, 44.89, 46.76)),
              Row("SoTA VFMs, linear probing, tracking, 3D point cloud, world model (NEUSIS)", "neusis",
                  (52.07, 54.12, 59.82, 68.71, 47.77, 47.34)))),
    Table(3, "ablation of the world model's information accumulation",
          ("F1 offline", "F1 online", "success"), (
              Row("world reasoning only", "reasoning-only", (48.68, 42.57, 59.78)),
              Row("+ naive accumulation", "naive", (48.55, 44.62, 58.33)),
              Row("+ Bayesian filtering (NEUSIS)", "neusis", (52.07, 54.12, 61.82)))),
    Table(4, "ablation of SNaC with ground-truth perception (cars within 25 m)",
          ("success", *_SEARCH), (
              Row("baseline (Fields2Cover, random AOI order)", "oracle-lawnmower", (20.83, 96.29, 104.64, 70.14, None)),
              Row("+ AOI selection", "oracle-selection", (43.75, 71.17, 133.20, 156.69, 210.41)),
              Row("+ MiniZinc optimisation", "oracle-optimised", (53.45, 79.88, 136.59, 195.67, 260.27)),
              Row("+ area coverage (SNaC)", "oracle", (54.51, 88.90, 133.95, 168.54, 219.35)))),
)}


def table(number: int) -> Table:
    """Table `number` (1-4); another number is a ValueError naming the ones there are."""
    if number not in TABLES:
        raise ValueError(f"--table: {number} is not one of the paper's tables ({', '.join(map(str, TABLES))})")
    return TABLES[number]


def side_by_side(t: Table, runs: Sequence[Run]) -> list[str]:
    """Markdown: each row's mean and 95 % interval here beside the paper's figure, per column; then each row
    minus the row above it on the same scenarios."""
    head = " | ".join(f"{c} ours | paper" for c in t.columns)
    lines = [f"## Table {t.number}: {t.title}", "",
             "Ours: mean ± 95 % interval over the scenarios (search times over those that found that many EOIs; "
             "n where fewer). Paper: its table, on AirSim's Neighborhood.", "",
             f"| row | preset | runs | {head} |", "|---|---|---|" + "---|---|" * len(t.columns)]
    for r in t.rows:
        mine = [x for x in runs if x["config_name"] == r.preset]
        cells = []
        for c, paper in zip(t.columns, r.paper):
            m, h, n = mean_ci([METRICS[c](x) for x in mine])
            count = f" (n={n})" if 0 < n < len(mine) else ""
            cells.append(fmt_mean(m, h, n) + count)
            cells.append("-" if paper is None else f"{paper:.1f}")
        lines.append(f"| {r.label} | `{r.preset}` | {len(mine)} | " + " | ".join(cells) + " |")
    lines += ["", "Each row minus the row above it, paired on the same scenarios (mean ± 95 % interval), beside the "
              "paper's difference:", "",
              f"| row | minus | scenarios | " + " | ".join(f"{c} ours | paper" for c in t.columns) + " |",
              "|---|---|---|" + "---|---|" * len(t.columns)]
    for before, after in zip(t.rows, t.rows[1:]):
        cells, common = [], 0
        for i, c in enumerate(t.columns):
            diffs, common = paired_diffs(runs, before.preset, after.preset, METRICS[c])
            cells.append(fmt_mean(*mean_ci(diffs), signed=True) + (f" (n={len(diffs)})" if len(diffs) != common else ""))
            a, b = after.paper[i], before.paper[i]
            cells.append("-" if a is None or b is None or math.isnan(a - b) else f"{a - b:+.1f}")
        lines.append(f"| {after.label} | {before.label} | {common} | " + " | ".join(cells) + " |")
    return lines
