"""SNaC planning latency: AOI-selection solves with CP-SAT and MiniZinc side by side, the travel-time matrix,
a coverage plan and a whole replan, for 4, 8 and 12 AOIs.

    .venv/bin/python benchmarks/planning_latency.py [--layouts 3] [--repeats 3] [--minizinc-limit 10] [--out FILE]

Layouts are synthetic and seeded (the generator makes at most 6 AOIs): n AOIs of 40-110 m on the
500 m world, 3 KOZs between them, random priors for 4 EOIs, the UAV at a corner; the camera is the
built-in simulator's (320x240, 90 deg, pitch -50 deg) at 30 m with the default perception's range.
Prints medians over layouts x repeats; the selection columns give each solver's status, objective
(F, -E) and time on the same instances, and whether the objectives agree.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon, box

from mission.frame import CameraIntrinsics
from mission.schema import AOI, EOI, KOZ, Mission, Start
from neusis.provenance import recorded
from snac import (AOITravel, Footprint, GridCoverage, Navigator, PlannerContext, build_problem, minizinc_solvers,
                  planners, prior_state, solve_cpsat, solve_minizinc)


def layout(n: int, seed: int) -> Mission:
    """n non-overlapping AOIs, 3 KOZs clear of them, 4 EOIs with random priors."""
    rng = np.random.default_rng(seed)
    aois: list[Polygon] = []
    while len(aois) < n:
        w, h = rng.uniform(40, 110, 2)
        x, y = rng.uniform(-240, 240 - w), rng.uniform(-240, 240 - h)
        cand = box(x, y, x + w, y + h)
        if all(cand.distance(a) > 10 for a in aois):
            aois.append(cand)
    kozs: list[Polygon] = []
    while len(kozs) < 3:
        w, h = rng.uniform(10, 40, 2)
        x, y = rng.uniform(-230, 230 - w), rng.uniform(-230, 230 - h)
        cand = box(x, y, x + w, y + h)
        if all(cand.distance(a) > 8 for a in aois) and cand.distance(box(-250, -250, -230, -230)) > 20:
            kozs.append(cand)
    eois = [f"e{k}" for k in range(4)]
    priors = rng.dirichlet(np.ones(n), size=len(eois)) * 0.9
    return Mission(start=Start(x=-240, y=-240, z=30), eois=[EOI(id=e, description="a red sedan") for e in eois],
                   aois=[AOI(id=f"a{i}", polygon=[tuple(p) for p in a.exterior.coords[:-1]],
                             priors={e: float(priors[k, i]) for k, e in enumerate(eois)}) for i, a in enumerate(aois)],
                   kozs=[KOZ(id=f"k{j}", polygon=[tuple(p) for p in k.exterior.coords[:-1]]) for j, k in enumerate(kozs)])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--layouts", type=int, default=3)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--minizinc-limit", type=float, default=10.0, help="MiniZinc time limit per phase (s)")
    p.add_argument("--sizes", default="4,8,12", help="numbers of AOIs")
    p.add_argument("--out", type=Path, help="also write what is printed to this results file, with date, machine and command")
    args = p.parse_args()
    with recorded(args.out, "SNaC planning latency"):
        run(args)


def run(args: argparse.Namespace) -> None:
    """Measure and print (snac planning latency)."""
    warnings.filterwarnings("ignore")
    k = CameraIntrinsics.from_fov(320, 240)
    fp = Footprint.of_camera(30.0, k.width, k.height, k.fx, k.fy, -50.0, 60.0)
    mzn = minizinc_solvers()
    print(f"MiniZinc solvers here: {', '.join(mzn) or 'none'}; CP-SAT: one worker, 1 s budget per objective")
    print("| AOIs | travel matrix ms | coverage plan ms | CP-SAT ms | CP-SAT status | MiniZinc ms | MiniZinc status "
          "| objectives: same / CP-SAT better / MiniZinc better | whole replan ms |")
    print("|---|---|---|---|---|---|---|---|---|")
    for n in (int(v) for v in args.sizes.split(",")):
        cols: dict[str, list[float]] = {c: [] for c in ("travel", "cover", "cpsat", "mzn", "replan")}
        statuses: dict[str, list[str]] = {"cpsat": [], "mzn": []}
        same: list[int] = []  # 0 same, 1 CP-SAT better, 2 MiniZinc better
        for seed in range(args.layouts):
            m = layout(n, 1000 * n + seed)
            nav = Navigator.for_mission(m)
            state = prior_state(m, nav, (-240.0, -240.0))
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                travel = AOITravel(m, nav)
                travel.warm()
                cols["travel"].append(time.perf_counter() - t0)
                cover = GridCoverage(m, nav, fp)
                t0 = time.perf_counter()
                cover.sweep("a0", (-240.0, -240.0), state)
                cols["cover"].append(time.perf_counter() - t0)
                problem = build_problem(state, travel, cover)
                a = solve_cpsat(problem, 1.0, 2.0)
                assert a is not None
                cols["cpsat"].append(a.seconds)
                statuses["cpsat"].append(a.status)
                if mzn:
                    b = solve_minizinc(problem, time_limit_s=args.minizinc_limit)
                    if b is not None:
                        cols["mzn"].append(b.seconds)
                        statuses["mzn"].append(b.status)
                        same.append(0 if a.objective == b.objective else 1 if a.objective > b.objective else 2)
                    else:
                        statuses["mzn"].append("no solution")
                plan = planners().create("snac", PlannerContext(m, nav, 70.0, 0, {}, fp))
                t0 = time.perf_counter()
                plan.plan(state)
                cols["replan"].append(time.perf_counter() - t0)

        def med(c: str) -> str:
            return f"{1000 * statistics.median(cols[c]):.0f}" if cols[c] else "-"

        def count(c: str) -> str:
            return ", ".join(f"{v} {s}" for s, v in sorted({s: statuses[c].count(s) for s in statuses[c]}.items()))
        print(f"| {n} | {med('travel')} | {med('cover')} | {med('cpsat')} | {count('cpsat')} | {med('mzn')} | "
              f"{count('mzn') or '-'} | {same.count(0)} / {same.count(1)} / {same.count(2)} | {med('replan')} |")


if __name__ == "__main__":
    main()
