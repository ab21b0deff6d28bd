"""The oracle lower bound on search times: the shortest flight, knowing where the EOIs are, that brings the
camera within reach of them, in the best order, around the KOZs.

For an order of the targets, the flight follows the navigator's path from where it is to the next target
and stops at the first point within `reach_m` of it (the footprint's ground reach); the k-th time is the
least, over all orders, of the time at which k targets have been reached. It ignores the camera's
heading and turns, so no planner can beat it; a ratio to it says how much a search costs over knowing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .navigation import NavigationError, Navigator

Point2 = tuple[float, float]


def reach_along(path: Sequence[Point2], target: Point2, reach_m: float) -> tuple[float, Point2]:
    """Length flown along a polyline until within `reach_m` of `target`, and the point reached there
    (the whole path and its end when it never comes that close)."""
    if math.dist(path[0], target) <= reach_m:
        return 0.0, path[0]
    flown = 0.0
    for a, b in zip(path, path[1:]):
        seg = math.dist(a, b)
        # first root of |a + u (b - a) - target| = reach_m for u in [0, 1], if the segment enters the circle
        dx, dy = b[0] - a[0], b[1] - a[1]
        fx, fy = a[0] - target[0], a[1] - target[1]
        qa, qb, qc = dx * dx + dy * dy, 2 * (fx * dx + fy * dy), fx * fx + fy * fy - reach_m ** 2
        disc = qb * qb - 4 * qa * qc
        if qa > 0 and disc >= 0:
            u = (-qb - math.sqrt(disc)) / (2 * qa)
            if 0.0 <= u <= 1.0:
                return flown + u * seg, (a[0] + u * dx, a[1] + u * dy)
        flown += seg
    return flown, path[-1]


def oracle_search_times(start: Point2, targets: Sequence[Point2], navigator: Navigator, reach_m: float,
                        speed_mps: float) -> list[float]:
    """The k-th entry: the least time (s) at which a flight from `start` has come within reach of k targets."""
    if not (math.isfinite(reach_m) and reach_m >= 0) or not (math.isfinite(speed_mps) and speed_mps > 0):
        raise ValueError(f"reach_m must be >= 0 and speed_mps > 0, got {reach_m!r}, {speed_mps!r}")
    goals = [navigator.nearest_free(t) if not navigator.is_free(t) else (float(t[0]), float(t[1]))
             for t in targets]
    best = [math.inf] * len(targets)

    def visit(here: Point2, clock: float, left: tuple[int, ...]) -> None:  # depth first over the orders
        k = len(targets) - len(left)
        for i in left:
            try:
                path = [here, goals[i]] if navigator.segment_free(here, goals[i]) else navigator.path(here, goals[i])
            except NavigationError:
                continue
            flown, there = reach_along(path, (float(targets[i][0]), float(targets[i][1])), reach_m)
            t = clock + flown / speed_mps
            best[k] = min(best[k], t)
            visit(there, t, tuple(j for j in left if j != i))

    visit((float(start[0]), float(start[1])), 0.0, tuple(range(len(targets))))
    return best
