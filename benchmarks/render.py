"""Render benchmark: RGB + depth + segmentation with weather effects, median ms per frame.

    .venv/bin/python benchmarks/render.py [--seeds 50000,50001] [--frames 20] [--sizes 320x240,640x480]
                                          [--world-sizes 500,2000] [--out FILE]

Frames are rendered along the scripted lawnmower flight over each scenario's AOIs (`neusis.flights`)
at the mission altitude, with the default gimbal pitch, for every weather and time of day; all configurations run in one process,
interleaved, so that the machine's background load affects them alike.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from mission import GeneratorRequest, generate_scenario
from mission.frame import CameraPose
from neusis.arguments import DEFAULT_CONDITIONS as CONDITIONS
from neusis.flights import flight_poses
from sim import BuiltinSimulator, SimConfig
from neusis.provenance import recorded

def poses_along_flight(scenario, n: int) -> list[CameraPose]:
    """n camera poses spread evenly along the scripted lawnmower flight (`neusis.flights`)."""
    poses = flight_poses(scenario)
    return [poses[int(i)] for i in np.linspace(0, len(poses) - 1, n).round()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="50000,50001")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--sizes", default="320x240,640x480")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--world-sizes", default="500,2000", help="world sizes (m) whose simulator reset is timed")
    ap.add_argument("--out", type=Path, help="also write what is printed to this results file, with date, machine and command")
    args = ap.parse_args()
    with recorded(args.out, "Render benchmark"):
        run(args)


def run(args: argparse.Namespace) -> None:
    """Measure and print (render benchmark)."""
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    times: dict[tuple[int, int, str, str], list[float]] = {}
    resets: list[float] = []
    for seed in (int(s) for s in args.seeds.split(",")):
        for weather, tod in CONDITIONS:
            scenario = generate_scenario(GeneratorRequest(seed=seed, weather=weather, time_of_day=tod))
            sims = {}
            for w, h in sizes:
                sims[(w, h)] = BuiltinSimulator(SimConfig(width=w, height=h, segmentation=True,
                                                          render_threads=args.threads))
                t0 = time.perf_counter()
                sims[(w, h)].reset(scenario)
                resets.append(time.perf_counter() - t0)
            poses = poses_along_flight(scenario, args.frames)
            for pose in poses:
                for (w, h), sim in sims.items():  # interleave sizes
                    t0 = time.perf_counter()
                    sim.render(pose)
                    times.setdefault((w, h, weather, tod), []).append((time.perf_counter() - t0) * 1000)
            for sim in sims.values():
                sim.close()
    print(f"render benchmark: seeds {args.seeds}, {args.frames} frames per scenario and condition, "
          f"{args.threads} render threads; RGB + depth + segmentation + weather + sensor noise")
    print(f"{'size':>9} {'condition':>12} {'median ms':>10} {'p90 ms':>8} {'n':>4}")
    for (w, h) in sizes:
        allv: list[float] = []
        for weather, tod in CONDITIONS:
            v = times[(w, h, weather, tod)]
            allv += v
            print(f"{w}x{h:<5} {weather + '/' + tod:>12} {statistics.median(v):10.1f} "
                  f"{float(np.percentile(v, 90)):8.1f} {len(v):4d}")
        print(f"{w}x{h:<5} {'all':>12} {statistics.median(allv):10.1f} {float(np.percentile(allv, 90)):8.1f} "
              f"{len(allv):4d}")
    print(f"simulator reset (scene build, shadow map, prior maps): median {statistics.median(resets):.2f} s "
          f"over {len(resets)} resets of 500 m worlds")
    seed = int(args.seeds.split(",")[0])
    w, h = sizes[0]
    for size_m in (int(s) for s in args.world_sizes.split(",")):
        scenario = generate_scenario(GeneratorRequest(seed=seed, size_m=size_m))
        sim = BuiltinSimulator(SimConfig(width=w, height=h, segmentation=True, render_threads=args.threads))
        t0 = time.perf_counter()
        sim.reset(scenario)
        print(f"simulator reset, {size_m} m world (seed {seed}, {w}x{h}): {time.perf_counter() - t0:.2f} s")
        sim.close()


if __name__ == "__main__":
    main()
