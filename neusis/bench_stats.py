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


def fmt_mean(m: float, h: float, n: int, signed: bool = False) -> str:
    """'m ± h' with one decimal (signed: '+m ± h'); '-' when there are no values."""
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


def _percent(kind: str, key: str) -> Callable[[Run], float | None]:
    """100 x a run's `kind` (online/offline) figure `key`; None where the run's metrics lack it."""
    def get(r: Run) -> float | None:
        v = r[kind].get(key)
        return None if v is None else 100 * v
    return get


def path_efficiency(r: Run) -> float | None:
    """Success weighted by the oracle's flight time over ours, as SPL does for paths (percent): the mean over a
    run's EOIs of bound_k / max(t_k, bound_k) for the k-th EOI found (0 for those not found), where t_k is the
    time to the k-th EOI and bound_k the oracle bound's (`metrics.json` oracle_search_time_s); None without
    a bound."""
    bounds, times, n = r.get("oracle_search_time_s"), r.get("search_time_s") or [], r.get("eois")
    if not bounds or not n:
        return None
    total = 0.0
    for k in range(n):
        t = times[k] if k < len(times) else None
        b = bounds[k] if k < len(bounds) else None
        if t is not None and b is not None:
            total += b / max(t, b) if max(t, b) > 0 else 1.0
    return 100 * total / n


#: Every per-run figure a bench table can show, by column name (percentages, seconds, counts).
METRICS: dict[str, Callable[[Run], float | None]] = {
    "F1 offline": _percent("offline", "f1"), "F1 online": _percent("online", "f1"),
    "success": lambda r: 100 * r["success_rate"],
    **{f"search {i + 1}": kth("search_time_s", i) for i in range(4)},
    "precision offline": _percent("offline", "precision"), "precision online": _percent("online", "precision"),
    "recall offline": _percent("offline", "recall"), "recall online": _percent("online", "recall"),
    "KOZ violations": lambda r: r["koz_violations"], "wall s": lambda r: r["wall_s"],
    "in view": lambda r: None if r.get("in_view") is None else 100 * r["in_view"],
    "path efficiency": path_efficiency,
    "wall ms/step": lambda r: 1000 * r["wall_s"] / r["frames"] if r.get("frames") else None,
}


def columns(*names: str) -> tuple[tuple[str, Callable[[Run], float | None]], ...]:
    """(name, figure) pairs of METRICS, in this order."""
    return tuple((n, METRICS[n]) for n in names)


PAIRED = columns("success", "F1 offline", "search 1")


def paired_table(runs: Sequence[Run], configs: Sequence[str]) -> list[str]:
    """Markdown: each configuration minus the one listed before it, on the scenarios both ran (mean and 95 %
    interval of the per-scenario differences)."""
    if len(configs) < 2:
        return []
    lines = ["Paired differences, each row minus the row above it, on the same scenarios (mean ± 95 % interval; "
             "search 1 over the scenarios where both found one).", "",
             "| config | minus | scenarios | " + " | ".join(name for name, _ in PAIRED) + " |",
             "|---|---|---|" + "---|" * len(PAIRED)]
    for before, after in zip(configs, configs[1:]):
        cells, common = [], 0
        for _, f in PAIRED:
            diffs, common = paired_diffs(runs, before, after, f)
            cells.append(fmt_mean(*mean_ci(diffs), signed=True) + (f" (n={len(diffs)})" if len(diffs) != common
                                                                     else ""))
        lines.append(f"| {after} | {before} | {common} | " + " | ".join(cells) + " |")
    return lines


def paired_diffs(runs: Sequence[Run], before: str, after: str,
                 f: Callable[[Run], float | None]) -> tuple[list[float], int]:
    """Per scenario that both configurations ran, `after`'s figure minus `before`'s (where both have one), and
    the number of such scenarios."""
    by = {(r["config_name"], r["scenario"]): r for r in runs}
    common = sorted({s for c, s in by if c == before} & {s for c, s in by if c == after})
    diffs = []
    for s in common:
        a, b = f(by[(after, s)]), f(by[(before, s)])
        if a is not None and b is not None:
            diffs.append(a - b)
    return diffs, len(common)
