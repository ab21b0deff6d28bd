"""Each configuration of two bench folders, the second minus the first, paired on the scenarios both ran.

    PYTHONPATH=. .venv/bin/python benchmarks/results/table1-standard-stop-gain-2026-12-24/rule_before_after.py BEFORE AFTER

Both folders are `neusis bench --out` folders of the same configurations (runs/CONFIG/SCENARIO/metrics.json);
prints a markdown table: success, offline F1 and online F1 (percent; mean ± 95 % interval of the paired
differences, won/tied/lost), and the mean mission time (simulated s) before -> after.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from neusis.bench_stats import mean_ci

METRICS = (("success", lambda m: 100 * m["success_rate"]), ("offline F1", lambda m: 100 * m["offline"]["f1"]),
           ("online F1", lambda m: 100 * m["online"]["f1"]))


def runs(bench: Path, config: str) -> dict[str, dict]:
    """Scenario -> metrics of a configuration's finished, scored runs."""
    out = {}
    for f in sorted((bench / "runs" / config).glob("*/metrics.json")):
        m = json.loads(f.read_text())
        if m.get("status") in ("time_limit", "all_reported") and m.get("scored", True):
            out[f.parent.name] = m
    return out


def main(before: Path, after: Path) -> None:
    head = "| config | scenarios | " + " | ".join(f"{n} after - before" for n, _ in METRICS) + " | mission s | to time limit |"
    print(head)
    print("|---|---|" + "---|" * (len(METRICS) + 2))
    for config in sorted(p.name for p in (after / "runs").iterdir() if p.is_dir()):
        a, b = runs(before, config), runs(after, config)
        common = sorted(set(a) & set(b))
        if not common:
            continue
        cells = []
        for _, f in METRICS:
            d = [f(b[s]) - f(a[s]) for s in common]
            m, h, _ = mean_ci(d)
            won, lost = sum(x > 1e-9 for x in d), sum(x < -1e-9 for x in d)
            cells.append(f"{m:+.1f} ± {h:.1f} ({won}/{len(d) - won - lost}/{lost})")
        t = [sum(r[s]["mission_time_s"] for s in common) / len(common) for r in (a, b)]
        lim = [sum(r[s]["status"] == "time_limit" for s in common) for r in (a, b)]
        print(f"| {config} | {len(common)} | " + " | ".join(cells)
              + f" | {t[0]:.1f} -> {t[1]:.1f} | {lim[0]} -> {lim[1]} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
