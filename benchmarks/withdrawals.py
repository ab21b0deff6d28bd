"""Withdrawn reports and what came after them: were they wrong, and was the EOI then reported correctly?

    .venv/bin/python benchmarks/withdrawals.py [--streams 'DIR/*.pkl'] [--runs BENCH/runs/neusis]
        [--excerpts 3] [--out FILE]

Sources: recorded GRiD streams (`neusis.worldmodel_eval.Stream` files) replayed through the default
Bayesian world model, and/or finished runs (folders with report.json and scenario.json, e.g. a bench's
`runs/CONFIG`). Every withdrawal is scored against the truth (`mission.scoring.MATCH_RADIUS_M`): was
the withdrawn report wrong, and is the EOI's next report after it correct, wrong, or missing? The
table counts each case; then `neusis explain`'s text of up to --excerpts cases in which a wrong
report was withdrawn and a correct one followed (the wrong report, its withdrawal, the correction).
"""

from __future__ import annotations

import argparse
import glob
import json
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from mission.io import load_scenario
from mission.schema import Scenario
from mission.scoring import is_correct, truth_centres
from mission.world import resolve_world
from neusis.worldmodel_eval import Stream, replay
from worldmodel import WorldModelConfig
from worldmodel.reports import Report


@dataclass(frozen=True)
class Case:
    """One withdrawal: where it came from, the report it took back, itself, and the EOI's next report."""

    source: str
    withdrawn_report: Report
    withdrawal: Report
    next_report: Report | None
    withdrawn_correct: bool
    next_correct: bool | None
    truth: str
    """What the withdrawn report's object really was, and where the EOI's car is."""

    @property
    def label(self) -> str:
        before = "correct" if self.withdrawn_correct else "wrong"
        after = {None: "no later report", True: "then a correct report", False: "then a wrong report"}
        return f"{before} report withdrawn, {after[self.next_correct]}"


def _cases(source: str, scenario: Scenario, online: list[Report], withdrawn: list[Report]) -> list[Case]:
    world = resolve_world(scenario)
    centres = truth_centres(scenario, world)

    def correct(r: Report) -> bool:
        return is_correct(centres, r.eoi_id, (r.x, r.y, r.z))

    def truth(r: Report) -> str:
        car = min(world.cars, key=lambda c: math.dist((r.x, r.y, r.z), c.centre))
        eoi = world.car(scenario.truth[r.eoi_id])
        desc = next(e.description for e in scenario.mission.eois if e.id == r.eoi_id)
        return (f"truth: the withdrawn report's object is a {car.color} {car.type} "
                f"({math.dist((r.x, r.y, r.z), car.centre):.1f} m away); {r.eoi_id} ('{desc}') is the {eoi.color} "
                f"{eoi.type} at ({eoi.centre[0]:.1f}, {eoi.centre[1]:.1f})")

    out = []
    for w in withdrawn:
        taken = w.evidence.get("withdraws", {})
        before = [r for r in online if r.eoi_id == w.eoi_id and r.object_id == w.object_id
                  and abs(r.t - taken.get("t", r.t)) < 1e-6]
        after = sorted((r for r in online if r.eoi_id == w.eoi_id and r.t > w.t), key=lambda r: r.t)
        if not before:
            raise SystemExit(f"{source}: the withdrawal of {w.eoi_id} at t={w.t} names no earlier report")
        nxt = after[0] if after else None
        out.append(Case(source, before[-1], w, nxt, correct(before[-1]), None if nxt is None else correct(nxt),
                        truth(before[-1])))
    return out


def from_streams(pattern: str) -> list[Case]:
    """Replay every stream matching `pattern` through the default world model and collect its withdrawals."""
    out = []
    for path in sorted(glob.glob(pattern)):
        s = Stream.load(Path(path))
        wm, online, _ = replay(s, WorldModelConfig())
        out += _cases(f"stream {Path(path).name}", s.scenario, online, list(wm.withdrawn))
    return out


def _report(d: dict) -> Report:
    return Report(d["eoi_id"], d["object_id"], d["x"], d["y"], d["z"], d["t"], d["probability"], d["kind"],
                  d.get("evidence", {}))


def from_runs(folder: Path) -> list[Case]:
    """The withdrawals of every finished run under `folder` (folders with report.json and scenario.json)."""
    out = []
    for report in sorted(folder.glob("*/report.json")):
        doc = json.loads(report.read_text())
        scenario = load_scenario(report.parent / "scenario.json")
        out += _cases(f"run {report.parent.name}", scenario, [_report(d) for d in doc["online"]],
                      [_report(d) for d in doc.get("withdrawn", [])])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--streams", help="a glob of recorded stream files (replayed with the default world model)")
    ap.add_argument("--runs", type=Path, help="a folder of finished runs (e.g. BENCH/runs/neusis)")
    ap.add_argument("--excerpts", type=int, default=3)
    ap.add_argument("--out", type=Path, help="also write the text to this file")
    args = ap.parse_args(argv)
    if not args.streams and not args.runs:
        ap.error("give --streams, --runs or both")
    cases = (from_streams(args.streams) if args.streams else []) + (from_runs(args.runs) if args.runs else [])
    lines = [f"{len(cases)} withdrawals ({', '.join(x for x in (args.streams, str(args.runs or '')) if x)}):", ""]
    lines += [f"- {label}: {n}" for label, n in sorted(Counter(c.label for c in cases).items())]
    lines += ["", "| source | EOI | withdrawn report (t, P) | withdrawal (t, P) | next report (t, P) | case |",
              "|---|---|---|---|---|---|"]
    for c in cases:
        nxt = "-" if c.next_report is None else f"{c.next_report.t:.1f} s, {c.next_report.probability:.2f}"
        lines.append(f"| {c.source} | {c.withdrawal.eoi_id} | {c.withdrawn_report.t:.1f} s, "
                     f"{c.withdrawn_report.probability:.2f} | {c.withdrawal.t:.1f} s, {c.withdrawal.probability:.2f} "
                     f"| {nxt} | {c.label} |")
    fixed = [c for c in cases if not c.withdrawn_correct and c.next_correct]
    for c in fixed[:args.excerpts]:
        lines += ["", f"### {c.source}, {c.withdrawal.eoi_id}: a wrong report withdrawn, then corrected", "", "```"]
        lines += [c.truth, c.withdrawn_report.explain(), c.withdrawal.explain(), c.next_report.explain(), "```"]  # type: ignore[union-attr]
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
