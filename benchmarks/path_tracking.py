"""Path-tracking benchmark: how far the simulated UAV (`sim.PointMassUAV`) strays from its commanded polyline.

    .venv/bin/python benchmarks/path_tracking.py [--paths 400] [--seed 0] [--speeds 2,5,10] [--out FILE]

Random paths as in tests/test_simulator.py::test_uav_stays_close_to_the_commanded_polyline (1-6 waypoints
in [-80, 80]^2 m at 20 m altitude from (0, 0, 20), speed in [2, 10] m/s or each of --speeds), flown at the
simulator's physics step; the figures are the per-path worst horizontal distance to the commanded polyline,
against the bound waypoint_tolerance_m + corner_error_m of `sim.UAVLimits`.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np
import shapely

from neusis.provenance import recorded
from sim import PointMassUAV, SimConfig, UAVLimits, UAVState

ALTITUDE_M = 20.0
HALF_SIZE_M = 80.0
MAX_WAYPOINTS = 6
SPEED_RANGE_MPS = (2.0, 10.0)


def random_path(rng: np.random.Generator) -> tuple[list[np.ndarray], float]:
    """1-6 waypoints uniform in [-80, 80]^2 m at 20 m and a speed uniform in [2, 10] m/s, as the test draws them."""
    while True:
        xy = rng.uniform(-HALF_SIZE_M, HALF_SIZE_M, size=(int(rng.integers(1, MAX_WAYPOINTS + 1)), 2))
        speed = float(rng.uniform(*SPEED_RANGE_MPS))
        if shapely.LineString([(0.0, 0.0), *map(tuple, xy)]).length > 1.0:  # the test's assume()
            return [np.array([x, y, ALTITUDE_M]) for x, y in xy], speed


def worst_deviation(path: list[np.ndarray], speed: float, limits: UAVLimits, dt: float) -> tuple[float, bool]:
    """Fly `path` from (0, 0, 20) at `speed`: worst distance (m) to the polyline, and whether it stopped at the end."""
    uav = PointMassUAV(UAVState(np.array([0.0, 0.0, ALTITUDE_M])), limits)
    uav.set_path(path, speed)
    line = shapely.LineString([(0.0, 0.0)] + [(float(p[0]), float(p[1])) for p in path])
    t_max = 4.0 * line.length / speed + 120.0  # far above the flight time; a UAV still flying then is stuck
    xy, t = [], 0.0
    while not uav.idle and t < t_max:
        uav.step(dt)
        t += dt
        xy.append(uav.state.position[:2].copy())
    worst = float(shapely.distance(line, shapely.points(np.array(xy))).max()) if xy else 0.0
    arrived = uav.idle and float(np.linalg.norm(uav.state.position[:2] - path[-1][:2])) < 0.2
    return worst, arrived


def summary(label: str, worst: list[float], bound: float) -> str:
    w = np.array(worst)
    return (f"{label:>8} {len(w):6d} {w.max():7.3f} {np.percentile(w, 99):7.3f} {np.percentile(w, 95):7.3f} "
            f"{np.median(w):7.3f} {int((w > bound).sum()):9d}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--paths", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--speeds", default=None,
                    help="comma-separated speeds (m/s): fly every path at each; default a random speed per path")
    ap.add_argument("--out", type=Path, help="also write what is printed to this results file, with date, machine and command")
    args = ap.parse_args()
    limits, dt = UAVLimits(), SimConfig().physics_dt_s
    bound = limits.waypoint_tolerance_m + limits.corner_error_m
    speeds = [float(s) for s in args.speeds.split(",")] if args.speeds else None
    rng = np.random.default_rng(args.seed)
    paths = [random_path(rng) for _ in range(args.paths)]
    t0 = time.perf_counter()
    worst: dict[str, list[float]] = {}
    not_arrived = 0
    top = (-math.inf, 0, 0.0)  # worst distance, path index, speed
    for i, (path, drawn) in enumerate(paths):
        for speed in speeds or [drawn]:
            d, arrived = worst_deviation(path, speed, limits, dt)
            worst.setdefault(f"{speed:g}" if speeds else "random", []).append(d)
            not_arrived += not arrived
            top = max(top, (d, i, speed))
    elapsed = time.perf_counter() - t0
    lines = [
        f"path tracking: {args.paths} random paths (seed {args.seed}), 1-{MAX_WAYPOINTS} waypoints in "
        f"[-{HALF_SIZE_M:g}, {HALF_SIZE_M:g}]^2 m at {ALTITUDE_M:g} m, "
        + (f"speeds {args.speeds} m/s" if speeds else
           f"speed uniform in [{SPEED_RANGE_MPS[0]:g}, {SPEED_RANGE_MPS[1]:g}] m/s") + f", dt {dt:g} s",
        f"bound: waypoint_tolerance_m + corner_error_m = {limits.waypoint_tolerance_m:g} + "
        f"{limits.corner_error_m:g} = {bound:g} m",
        "per-path worst distance to the commanded path (m):",
        f"{'speed':>8} {'paths':>6} {'max':>7} {'p99':>7} {'p95':>7} {'median':>7} {'> bound':>9}",
        *(summary(k, v, bound) for k, v in worst.items()),
    ]
    if speeds and len(speeds) > 1:
        lines.append(summary("all", [d for v in worst.values() for d in v], bound))
    lines += [f"worst: {top[0]:.3f} m on path {top[1]} at {top[2]:.3g} m/s; "
              f"{not_arrived} flights did not stop at their last waypoint",
              f"time: {elapsed:.1f} s"]
    with recorded(args.out, "Path-tracking benchmark"):
        print("\n".join(lines))


if __name__ == "__main__":
    main()
