"""How much of the time limit the lawnmower needs to sweep every AOI once: the paper's premise, measured.

    .venv/bin/python benchmarks/scenario_load.py [--seeds 50000..50023] [--speeds 10,5] [--out FILE]

The paper's planning section rests on "the given time, which is insufficient to cover all AOIs". For each
scenario this prints the lawnmower's sweep of every AOI (the `lawnmower` planner's lanes, from the built-in
camera's swath at the mission altitude), the shortest order to visit them all from the start around the KOZs
(every order tried, from the travel-time matrix SNaC uses), and their sum as a share of the time limit at
each speed: the load. Below 1 there is time to sweep every AOI (in the best order; the `lawnmower`
planner flies a random one, so for it the load is a lower bound).
"""

from __future__ import annotations

import argparse
import itertools
import statistics
from pathlib import Path

from mission import GeneratorRequest, generate_scenario
from neusis.agent import make_navigator
from neusis.arguments import parse_seeds
from neusis.provenance import recorded
from neusis.run_config import load_config
from sim.simulator import SimConfig
from snac.lawnmower import BoustrophedonCoverage, swath_width
from snac.state import prior_state
from snac.travel import AOITravel


def load(seed: int, speeds: list[float], config_name: str) -> tuple[int, int, float, float, list[float]]:
    """(AOIs, EOIs, sweep m, shortest visiting order m, load at each speed) of the scenario of `seed`."""
    config = load_config(config_name)
    scenario = generate_scenario(GeneratorRequest(seed=seed))
    m, nav = scenario.mission, make_navigator(config, scenario)
    cam = SimConfig()
    swath = swath_width(m.altitude_m, cam.hfov_deg, cam.gimbal_pitch_deg, config.swath_overlap)
    cover = BoustrophedonCoverage(m, nav, swath)
    state = prior_state(m, nav, (m.start.x, m.start.y), speed_mps=1.0)  # seconds at 1 m/s = metres
    ids = [a.id for a in m.aois]
    sweep_m = sum(cover.sweep_time_s(a, state) for a in ids)
    travel = AOITravel(m, nav)
    travel.warm()
    between, start = travel.between(ids, 1.0), travel.from_point((m.start.x, m.start.y), ids, 1.0)
    order_m = min(start[p[0]] + sum(between[a][b] for a, b in zip(p, p[1:]))
                  for p in itertools.permutations(range(len(ids))))
    return len(ids), len(m.eois), sweep_m, order_m, [(sweep_m + order_m) / v / m.time_limit_s for v in speeds]


def run(args: argparse.Namespace) -> None:
    """Measure and print."""
    speeds = [float(v) for v in args.speeds.split(",")]
    print(f"scenario load: the lawnmower ({args.config}'s swath) sweeping every AOI once, in the best order")
    head = " | ".join(f"load at {v:g} m/s" for v in speeds)
    print(f"| seed | AOIs | EOIs | sweep m | visiting order m | {head} |")
    print("|---|---|---|---|---|" + "---|" * len(speeds))
    loads: list[list[float]] = [[] for _ in speeds]
    for seed in args.seeds:
        n_aoi, n_eoi, sweep_m, order_m, ls = load(seed, speeds, args.config)
        for k, v in enumerate(ls):
            loads[k].append(v)
        print(f"| {seed} | {n_aoi} | {n_eoi} | {sweep_m:.0f} | {order_m:.0f} | "
              + " | ".join(f"{v:.2f}" for v in ls) + " |", flush=True)
    for v, ls in zip(speeds, loads):
        print(f"at {v:g} m/s: median load {statistics.median(ls):.2f}, max {max(ls):.2f}; "
              f"{sum(x > 1 for x in ls)} of {len(ls)} scenarios cannot be swept whole within the limit")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=parse_seeds, default=parse_seeds("50000..50023"))
    ap.add_argument("--speeds", default="10,5", help="UAV speeds, m/s, comma-separated (default 10,5)")
    ap.add_argument("--config", default="oracle-lawnmower", help="whose swath overlap and KOZ margin (default "
                                                                 "oracle-lawnmower)")
    ap.add_argument("--out", type=Path, help="also write what is printed to this results file, with date, machine "
                                             "and command")
    args = ap.parse_args()
    with recorded(args.out, "Scenario load"):
        run(args)


if __name__ == "__main__":
    main()
