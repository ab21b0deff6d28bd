"""Statistics of a bench: means with 95 % intervals, search times against the oracle bound, and paired
differences between configurations on the same scenarios."""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Sequence
from typing import Any

Run = dict[str, Any]


def _t95(n: int) -> float:
    """Two-sided 95 % Student t quantile for n - 1 degrees of freedom."""
    table = {1: 12.71, 2: 4.30, 3: 3.18, 4: 2.78, 5: 2.57, 6: 2.45, 7: 2.36, 8: 2.31, 9: 2.26, 10: 2.23, 12: 2.18,
             15: 2.13, 20: 2.09, 25: 2.06, 30: 2.04, 40: 2.02, 60: 2.00, 120: 1.98}
    df = n - 1
    if df < 1:
        return float("nan")
    below = max(k for k in table if k <= df)  # the nearest smaller df: a (slightly) wider, never narrower, interval
    return table[below] if df <= 120 else 1.96


def mean_ci(values: Sequence[float | None]) -> tuple[float, float, int]:
    """Mean, 95 % half-width (t), count of the non-missing values."""
    v = [x for x in values if x is not None and not (isinstance(x, float) and math.isnan(x))]
    if not v:
        return float("nan"), float("nan"), 0
    m = statistics.fmean(v)
    h = _t95(len(v)) * statistics.stdev(v) / math.sqrt(len(v)) if len(v) > 1 else float("nan")
    return m, h, len(v)


def _fmt(m: float, h: float, n: int, signed: bool = False) -> str:
    if n == 0:
        return "-"
    body = f"{m:+.1f}" if signed else f"{m:.1f}"
    return body + (f" ± {h:.1f}" if not math.isnan(h) else "")


def kth(key: str, k: int) -> Callable[[Run], float | None]:
    """The k-th entry of a run's list field `key` (None when the list is shorter or missing)."""
    def get(r: Run) -> float | None:
        v = r.get(key) or []
        return v[k] if k < len(v) else None
    return get


def bound_table(runs: Sequence[Run], configs: Sequence[str]) -> list[str]:
    """Markdown: per configuration and k, the mean time to the k-th EOI, the mean oracle bound over the same
    runs and their ratio (the runs that found k EOIs and have a bound)."""
    lines = ["Search time against the oracle bound (the shortest flight that brings the camera within reach of "
             "k EOIs, knowing where they are): mean time / mean bound = ratio (n runs).", "",
             "| config | 1st | 2nd | 3rd | 4th |", "|---|---|---|---|---|"]
    for c in configs:
        cells = []
        for k in range(4):
            pairs = [(kth("search_time_s", k)(r), kth("oracle_search_time_s", k)(r)) for r in runs
                     if r["config_name"] == c]
            pairs = [(t, b) for t, b in pairs if t is not None and b is not None]
            if not pairs:
                cells.append("-")
                continue
            t, b = statistics.fmean(p[0] for p in pairs), statistics.fmean(p[1] for p in pairs)
            cells.append(f"{t:.1f} / {b:.1f} = {t / b:.2f} (n={len(pairs)})" if b > 0 else f"{t:.1f} / 0")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return lines


PAIRED: tuple[tuple[str, Callable[[Run], float | None]], ...] = (
    ("success", lambda r: 100 * r["success_rate"]),
    ("F1 offline", lambda r: 100 * r["offline"]["f1"]),
    ("search 1", kth("search_time_s", 0)),
)


def paired_table(runs: Sequence[Run], configs: Sequence[str]) -> list[str]:
    """Markdown: each configuration minus the one listed before it, on the scenarios both ran (mean and 95 %
    interval of the per-scenario differences)."""
    if len(configs) < 2:
        return []
    lines = ["Paired differences, each row minus the row above it, on the same scenarios (mean ± 95 % interval; "
             "search 1 over the scenarios where both found one).", "",
             "| config | minus | scenarios | " + " | ".join(name for name, _ in PAIRED) + " |",
             "|---|---|---|" + "---|" * len(PAIRED)]
    by = {(r["config_name"], r["scenario"]): r for r in runs}
    for before, after in zip(configs, configs[1:]):
        common = sorted({s for c, s in by if c == before} & {s for c, s in by if c == after})
        cells = []
        for _, f in PAIRED:
            diffs = []
            for s in common:
                a, b = f(by[(after, s)]), f(by[(before, s)])
                if a is not None and b is not None:
                    diffs.append(a - b)
            cells.append(_fmt(*mean_ci(diffs), signed=True) + (f" (n={len(diffs)})" if len(diffs) != len(common)
                                                                 else ""))
        lines.append(f"| {after} | {before} | {len(common)} | " + " | ".join(cells) + " |")
    return lines
