"""A bench's figures: success and F1 per configuration and condition, EOIs found against time with the oracle
bound, and a gallery page of every run's trajectory picture.

Drawn with matplotlib's object API (`Figure` + `FigureCanvasAgg`), as `neusis.bev_plot`, never pyplot.
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mission import atomic_write_text

from .bench_stats import METRICS, mean_ci
from .reliability import BINS, reliability

Run = dict[str, Any]

#: The figures `write_figures` makes, by file name.
FIGURES = ("conditions.png", "found_vs_time.png", "reliability.png", "gallery.html")


def condition(r: Run) -> str:
    """A run's weather/time of day (from its metrics.json)."""
    return f"{r.get('weather', '?')}/{r.get('time_of_day', '?')}"


def _save(fig: Figure, path: Path) -> None:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)


def conditions_figure(runs: Sequence[Run], configs: Sequence[str], path: Path) -> None:
    """Grouped bars: success rate and offline F1 (mean and 95 % interval) per condition, one bar per configuration."""
    conds = sorted({condition(r) for r in runs}, key=lambda c: (c != "clear/day", c))
    fig = Figure(figsize=(max(6.0, 1.1 * len(conds) * max(1, len(configs)) / 2 + 2), 6.5))
    width = 0.8 / max(1, len(configs))
    x = np.arange(len(conds) + 1)
    for row, (metric, title) in enumerate((("success", "success rate (%)"), ("F1 offline", "offline F1 (%)"))):
        ax = fig.add_subplot(2, 1, row + 1)
        for i, c in enumerate(configs):
            means, halves = [], []
            for cond in [*conds, "all"]:
                vals = [METRICS[metric](r) for r in runs if r["config_name"] == c and (cond == "all" or condition(r) == cond)]
                m, h, n = mean_ci(vals)
                means.append(m if n else 0.0)
                halves.append(h if n > 1 else 0.0)
            low = [min(h, m) for m, h in zip(means, halves)]  # the interval clipped to [0, 100] %
            high = [min(h, 100 - m) for m, h in zip(means, halves)]
            ax.bar(x + (i - (len(configs) - 1) / 2) * width, means, width, yerr=[low, high], capsize=2, label=c)
        ax.set_xticks(x, [*conds, "all"], fontsize=8)
        ax.set_ylim(0, 105)
        ax.set_ylabel(title)
        ax.grid(axis="y", alpha=0.3)
        if row == 0:
            ax.legend(fontsize=7, ncol=min(4, len(configs)), loc="lower left", bbox_to_anchor=(0.0, 1.01))
    fig.suptitle("per condition (mean ± 95 % interval over scenarios)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def found_curve(times: Sequence[Sequence[float | None]], total: int, grid: np.ndarray) -> np.ndarray:
    """Share of `total` EOIs found by each time in `grid`, from each run's sorted times to its k-th EOI."""
    flat = np.array(sorted(t for ts in times for t in ts if t is not None), dtype=np.float64)
    return np.searchsorted(flat, grid, side="right") / max(1, total)


def found_figure(runs: Sequence[Run], configs: Sequence[str], path: Path) -> None:
    """The share of EOIs found against mission time for each configuration, and the oracle bound's (the shortest
    flight that brings the camera within reach of them) over the same scenarios."""
    fig = Figure(figsize=(7.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    limit = max([float(r.get("mission_time_s") or 0.0) for r in runs] + [300.0])
    grid = np.linspace(0.0, limit, 301)
    bound_runs: dict[str, Run] = {}
    for c in configs:
        mine = [r for r in runs if r["config_name"] == c]
        if not mine:
            continue
        total = sum(int(r.get("eois") or 0) for r in mine)
        ax.plot(grid, 100 * found_curve([r.get("search_time_s") or [] for r in mine], total, grid), label=c)
        for r in mine:
            if r.get("oracle_search_time_s"):
                bound_runs.setdefault(r["scenario"], r)
    if bound_runs:
        b = list(bound_runs.values())
        total = sum(int(r.get("eois") or 0) for r in b)
        ax.plot(grid, 100 * found_curve([r["oracle_search_time_s"] for r in b], total, grid), "k--",
                label="oracle bound")
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel("EOIs found (%)")
    ax.set_ylim(0, 102)
    ax.set_xlim(0, limit)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("EOIs found against time")
    fig.tight_layout()
    _save(fig, path)


def reliability_figure(runs: Sequence[Run], configs: Sequence[str], path: Path) -> None:
    """Reliability diagram of P(match) per configuration (runs' `calibration` pairs), with the pairs per bin."""
    fig = Figure(figsize=(6.0, 7.0))
    ax, hx = fig.add_subplot(4, 1, (1, 3)), fig.add_subplot(4, 1, 4)
    ax.plot([0, 1], [0, 1], color="0.6", ls="--", lw=1, label="perfect calibration")
    drawn = 0
    for i, c in enumerate(configs):
        pairs = [x for r in runs if r["config_name"] == c for x in (r.get("calibration") or [])]
        if not pairs:
            continue
        rows, ece = reliability(pairs)
        pts = [(b["mean_p"], b["freq"]) for b in rows if b["n"]]
        ax.plot(*zip(*pts), marker="os^vDx"[i % 6], label=f"{c} (ECE {ece:.3f}, {len(pairs)} pairs)")
        hx.bar(np.arange(BINS) / BINS + (i + 0.5) / (BINS * (len(configs) + 1)), [b["n"] for b in rows],
               width=1 / (BINS * (len(configs) + 1)))
        drawn += 1
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_ylabel("observed frequency (object within 5 m of the EOI's car)")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    ax.set_title("P(match) reliability at the end of each mission" + ("" if drawn else ": no pairs"), fontsize=9)
    hx.set_yscale("log")
    hx.set_xlim(0, 1)
    hx.set_xlabel("predicted P(match)")
    hx.set_ylabel("pairs")
    fig.tight_layout()
    _save(fig, path)


def gallery_page(runs: Sequence[Run], configs: Sequence[str], out: Path) -> str:
    """An HTML page: one row per scenario, one trajectory picture per configuration (links relative to `out`)."""
    scenarios = sorted({r["scenario"] for r in runs})
    by = {(r["config_name"], r["scenario"]): r for r in runs}
    head = "".join(f"<th>{html.escape(c)}</th>" for c in configs)
    rows = []
    for s in scenarios:
        cells = []
        for c in configs:
            r = by.get((c, s))
            pic = Path("runs") / Path(c).stem / s / "trajectory.png"
            if r is None or not (out / pic).is_file():
                cells.append("<td>-</td>")
                continue
            caption = (f"success {r['success_rate']:.2f}, F1 off {r['offline']['f1']:.2f}"
                       if r.get("success_rate") is not None else html.escape(str(r.get("status"))))
            cells.append(f'<td><a href="{pic}"><img src="{pic}" width="260"></a><br>{caption}</td>')
        rows.append(f"<tr><th>{html.escape(s)}</th>{''.join(cells)}</tr>")
    return ("<!doctype html><html><head><meta charset='utf-8'><title>neusis bench gallery</title>"
            "<style>td,th{vertical-align:top;font:12px sans-serif;padding:4px}</style></head><body>"
            f"<h1>Trajectories</h1><table><tr><th>scenario</th>{head}</tr>{''.join(rows)}</table></body></html>\n")


def write_figures(runs: Sequence[Run], configs: Sequence[str], out: Path) -> list[Path]:
    """Write `FIGURES` into `out` from the scored runs; returns their paths (none when there are no runs)."""
    if not runs:
        return []
    conditions_figure(runs, configs, out / "conditions.png")
    found_figure(runs, configs, out / "found_vs_time.png")
    reliability_figure(runs, configs, out / "reliability.png")
    atomic_write_text(out / "gallery.html", gallery_page(runs, configs, out))
    return [out / name for name in FIGURES]
