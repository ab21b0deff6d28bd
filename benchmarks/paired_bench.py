"""A bench's configurations against one reference, paired on the same scenarios, pooled and by condition.

    .venv/bin/python benchmarks/paired_bench.py BENCH_DIR [--reference neusis] [--out FILE]

Reads every finished run under BENCH_DIR/runs/CONFIG/SCENARIO/metrics.json (what `neusis bench` writes)
and prints, for all scenarios and separately for the clear-day ones and the rest (adverse):
  - per configuration: runs, success, F1 offline, F1 online (mean and 95 % interval over runs), online
    reports withdrawn (of them correct), the share of missions that ran to the time limit, the mean
    mission time, and the tracking figures pooled over the runs' `tracking` counts (id share, ID
    switches; `mission.track_scoring`), "off" for runs whose configuration has tracking off (the `none`
    tracker gives every detection a fresh id, so its figures would read 100 % by construction);
  - the reference minus each other configuration, paired per scenario (mean and 95 % interval of the
    differences, `neusis.bench_stats.mean_ci`), with the scenarios it won, tied and lost.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from mission.io import load_scenario
from mission.scoring import is_correct, truth_centres
from mission.track_scoring import TrackCounts
from neusis.bench_stats import mean_ci
from neusis.provenance import collect
from neusis.run_config import RunConfig

Run = dict[str, Any]
METRICS: tuple[tuple[str, Callable[[Run], float]], ...] = (
    ("success", lambda r: 100 * r["success_rate"]),
    ("F1 offline", lambda r: 100 * r["offline"]["f1"]),
    ("F1 online", lambda r: 100 * r["online"]["f1"]),
)


def _offline(run_dir: Path) -> list[dict[str, Any]]:
    """The run's offline reports: EOI, P(match), and whether it is correct (`mission.scoring.MATCH_RADIUS_M`)."""
    report, scenario_file = run_dir / "report.json", run_dir / "scenario.json"
    if not (report.is_file() and scenario_file.is_file()):
        return []
    centres = truth_centres(load_scenario(scenario_file))
    return [{"eoi": x["eoi_id"], "probability": x["probability"],
             "correct": is_correct(centres, x["eoi_id"], (x["x"], x["y"], x["z"]))}
            for x in json.loads(report.read_text())["offline"]]


def _tracker(run_dir: Path) -> str | None:
    """The track backend of the run's configuration (config.json), None when the file is missing."""
    path = run_dir / "config.json"
    if not path.is_file():
        return None
    return RunConfig.model_validate_json(path.read_text()).tool_config().backends.get("track")


def load(bench: Path) -> dict[str, dict[str, Run]]:
    """config -> scenario -> metrics of every scored run."""
    out: dict[str, dict[str, Run]] = {}
    for path in sorted(bench.glob("runs/*/*/metrics.json")):
        m = json.loads(path.read_text())
        if m.get("scored") and m.get("status") in ("time_limit", "all_reported"):
            m["_offline"] = _offline(path.parent)
            m["_tracker"] = _tracker(path.parent)
            out.setdefault(path.parent.parent.name, {})[path.parent.name] = m
    return out


def _ci(values: Sequence[float], signed: bool = False) -> str:
    m, h, n = mean_ci(list(values))
    if n == 0:
        return "-"
    return (f"{m:+.1f}" if signed else f"{m:.1f}") + ("" if math.isnan(h) else f" ± {h:.1f}")


def _pct(a: float | None) -> str:
    return "-" if a is None else f"{100 * a:.1f} %"


def _low_offline(r: Run, low: float) -> tuple[int, int]:
    """The run's offline reports below `low` P(match), and how many of them were correct."""
    doubted = [x for x in r["_offline"] if x["probability"] < low]
    return len(doubted), sum(x["correct"] for x in doubted)


def section(title: str, runs: dict[str, dict[str, Run]], scenarios: set[str], reference: str,
            configs: Sequence[str], low: float) -> list[str]:
    """The two tables of one subset of scenarios."""
    lines = [f"### {title} ({len(scenarios)} scenarios)", "",
             "| config | runs | " + " | ".join(n for n, _ in METRICS) + f" | withdrawn (correct) | offline P < {low:g} "
             "(correct) | to time limit | mission s | track-id share | ID switches |",
             "|---|---|" + "---|" * (len(METRICS) + 6)]
    for c in configs:
        rs = [runs[c][s] for s in sorted(scenarios) if s in runs.get(c, {})]
        if not rs:
            continue
        tracks = TrackCounts()
        with_ids = [r for r in rs if r.get("tracking") and r.get("_tracker") != "none"]
        for r in with_ids:
            tracks.add(TrackCounts(**{k: r["tracking"][k] for k in TrackCounts.__dataclass_fields__}))
        tracked = len(with_ids)
        wd = sum(r["online"].get("withdrawn", 0) for r in rs)
        wdc = sum(r["online"].get("withdrawn_correct", 0) for r in rs)
        limit = sum(r["status"] == "time_limit" for r in rs)
        low_n, low_ok = (sum(x) for x in zip(*(_low_offline(r, low) for r in rs)))
        off = all(r.get("_tracker") == "none" for r in rs)
        t_cells = ([_pct(tracks.id_share), f"{_pct(tracks.switch_rate)} ({tracks.switches}/{tracks.pairs})"]
                   if tracked else ["off", "off"] if off else ["-", "-"])
        if tracked and tracked != len(rs):
            t_cells[0] += f" (n={tracked})"
        lines.append(f"| {c} | {len(rs)} | " + " | ".join(_ci([f(r) for r in rs]) for _, f in METRICS)
                     + f" | {wd} ({wdc}) | {low_n} ({low_ok}) | {limit}/{len(rs)} | {_ci([r['mission_time_s'] for r in rs])} | "
                     + " | ".join(t_cells) + " |")
    lines += ["", f"Paired: {reference} minus each configuration on the scenarios both ran (mean ± 95 % interval; "
              "won / tied / lost scenarios on that metric).", "",
              "| minus | scenarios | " + " | ".join(n for n, _ in METRICS) + " |", "|---|---|" + "---|" * len(METRICS)]
    for c in configs:
        if c == reference:
            continue
        common = sorted(s for s in scenarios if s in runs.get(c, {}) and s in runs.get(reference, {}))
        if not common:
            continue
        cells = []
        for _, f in METRICS:
            d = [f(runs[reference][s]) - f(runs[c][s]) for s in common]
            won, lost = sum(x > 1e-9 for x in d), sum(x < -1e-9 for x in d)
            cells.append(f"{_ci(d, signed=True)} ({won}/{len(d) - won - lost}/{lost})")
        lines.append(f"| {c} | {len(common)} | " + " | ".join(cells) + " |")
    return lines + [""]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bench", type=Path)
    ap.add_argument("--reference", default="neusis")
    ap.add_argument("--low", type=float, default=0.5, help="count offline reports below this P(match)")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    runs = load(args.bench)
    if args.reference not in runs:
        raise SystemExit(f"paired_bench: no finished runs of {args.reference!r} under {args.bench}/runs")
    configs = [args.reference] + sorted(c for c in runs if c != args.reference)
    every = set().union(*(set(v) for v in runs.values()))

    def condition(s: str) -> tuple[str, str]:
        m = next(runs[c][s] for c in configs if s in runs[c])
        return m["weather"], m["time_of_day"]

    clear = {s for s in every if condition(s) == ("clear", "day")}
    lines = [f"## {args.bench}: {', '.join(configs)}", ""]
    lines += section("all", runs, every, args.reference, configs, args.low)
    lines += section("clear day", runs, clear, args.reference, configs, args.low)
    lines += section("adverse (fog, snow, rain, dusk, night)", runs, every - clear, args.reference, configs, args.low)
    text = "\n".join(lines)
    print(text)
    if args.out:  # the tables stay markdown, under the provenance block (date, machine, command)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(f"{collect(None if argv is None else [__file__, *argv]).markdown()}\n{text}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
