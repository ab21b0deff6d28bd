"""Area Coverage: an AOI as a grid of ground viewpoints, swept greedily nearest-first (the paper's section 3.3).

The viewpoints lie on a lattice over the AOI's free part (outside the inflated KOZs), `spacing` apart
across the lanes, where spacing = the footprint's swath x (1 - overlap), and as far along them. The
sweep starts from the UAV and flies to the nearest viewpoint not yet seen, again and again (distance
counted `lane_bias` times over across the lanes, so the sweep runs along them), routing the joins that
are not free around the KOZs. A viewpoint leaves the open set when the world model's coverage map shows
its ground seen, when the UAV has been within `visit_m` of it at a replan (the camera looks ahead, so
the ground right below is seen only on the way there), and, while planning, when the footprint predicts that a leg already flown sees it (the
camera looks ahead, so flying towards a viewpoint sees it before arriving). The sweep ends when no
viewpoint is open or the AOI's time budget is spent. Once every viewpoint of an AOI has been seen, the
next sweep of it is a second pass with the lanes across the first ones: the cars there are then seen
from another direction (the paper's observation that viewing angles matter). The coverage map cannot
tell a second look from the first, so each sweep over ground already seen multiplies what Selection
expects to find there by `revisit_discount` (`revisit_factor`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import contains_xy
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from mission.schema import Mission

from .footprint import Footprint
from .lawnmower import lane_angle
from .navigation import SWEEP_CLEARANCE_M, Navigator
from .state import PlanningState

Point2 = tuple[float, float]


@dataclass(frozen=True)
class _AOIGrid:
    points: np.ndarray  # N x 2 viewpoints (ENU)
    angle: float  # lane direction of the first pass (rad)


class GridCoverage:
    """Coverage: greedy nearest-unseen-viewpoint sweeps of each AOI's free part (see the module docstring)."""

    def __init__(self, mission: Mission, navigator: Navigator, footprint: Footprint, overlap: float = 0.2,
                 lane_bias: float = 2.0, revisit_discount: float = 0.5, visit_m: float = 5.0) -> None:
        if not (math.isfinite(overlap) and 0 <= overlap < 1):
            raise ValueError(f"overlap: expected a number in [0, 1), got {overlap!r}")
        if not (math.isfinite(lane_bias) and lane_bias >= 1):
            raise ValueError(f"lane_bias: expected a number >= 1, got {lane_bias!r}")
        if not (math.isfinite(revisit_discount) and 0 <= revisit_discount <= 1):
            raise ValueError(f"revisit_discount: expected a number in [0, 1], got {revisit_discount!r}")
        self.revisit_discount = float(revisit_discount)
        self.visit_m = float(visit_m)
        self._revisits: dict[str, int] = {}
        self._visited: dict[str, np.ndarray] = {}
        swath = footprint.swath_m()
        if swath <= 0:
            raise ValueError("footprint: the camera sees no ground at the mission altitude")
        self.footprint = footprint
        self.spacing_m = swath * (1.0 - overlap)
        self.lane_bias = float(lane_bias)
        self._grids: dict[str, _AOIGrid] = {}
        for aoi in mission.aois:
            poly = Polygon(aoi.polygon)
            angle = lane_angle(poly)
            self._grids[aoi.id] = _AOIGrid(self._lattice(navigator.free_part(aoi.polygon, SWEEP_CLEARANCE_M), angle), angle)

    def _lattice(self, region: BaseGeometry, angle: float) -> np.ndarray:
        """Lattice points `spacing_m` apart over the region, lanes along `angle`, centred on it."""
        if region.is_empty or region.area < 1e-9:
            return np.zeros((0, 2))
        c, s = math.cos(angle), math.sin(angle)
        coords = shapely.get_coordinates(region)  # holes lie inside the exterior: they do not move the extent
        u = coords[:, 0] * c + coords[:, 1] * s
        v = -coords[:, 0] * s + coords[:, 1] * c
        axes = []
        for lo, hi in ((u.min(), u.max()), (v.min(), v.max())):
            n = max(1, math.ceil((hi - lo) / self.spacing_m - 1e-9))
            first = lo + (hi - lo - (n - 1) * self.spacing_m) / 2
            axes.append(first + self.spacing_m * np.arange(n))
        uu, vv = np.meshgrid(*axes)
        pts = np.stack([uu.ravel() * c - vv.ravel() * s, uu.ravel() * s + vv.ravel() * c], axis=1)
        pts = pts[contains_xy(region, pts[:, 0], pts[:, 1])]
        if not len(pts):  # a region narrower than the lattice: one viewpoint inside it
            p = region.representative_point()
            pts = np.array([[p.x, p.y]])
        return pts

    def viewpoints(self, aoi_id: str) -> np.ndarray:
        """The AOI's viewpoints (N x 2)."""
        return self._grids[aoi_id].points.copy()

    def _open(self, aoi_id: str, state: PlanningState | None) -> tuple[np.ndarray, float]:
        """The viewpoints still to see and the lane direction: the unseen ones along the first pass's lanes,
        or all of them across those lanes once every one has been seen."""
        grid = self._grids[aoi_id]
        if state is None:
            return np.ones(len(grid.points), dtype=bool), grid.angle
        visited = self._visited.setdefault(aoi_id, np.zeros(len(grid.points), dtype=bool))
        visited |= np.hypot(*(grid.points - np.asarray(state.position)).T) <= self.visit_m
        unseen = ~state.coverage.seen_at(grid.points) & ~visited
        if unseen.any():
            return unseen, grid.angle
        return np.ones(len(grid.points), dtype=bool), grid.angle + math.pi / 2

    def sweep(self, aoi_id: str, start: Point2, state: PlanningState | None = None) -> list[Point2]:
        """Viewpoints in the order flown from `start` (the joins are routed by the planner); a sweep of ground
        already seen counts as a revisit."""
        todo, angle = self._open(aoi_id, state)
        if state is not None and angle != self._grids[aoi_id].angle:  # a pass over ground seen before
            self._revisits[aoi_id] = self._revisits.get(aoi_id, 0) + 1
        return self._tour(aoi_id, start, todo, angle)

    def revisit_factor(self, aoi_id: str) -> float:
        """What is left to find in the AOI relative to its belief, after the sweeps of ground already seen."""
        return self.revisit_discount ** self._revisits.get(aoi_id, 0)

    def _tour(self, aoi_id: str, start: Point2, todo: np.ndarray, angle: float) -> list[Point2]:
        """Greedy nearest-open-viewpoint tour from `start`, dropping the viewpoints each leg is predicted to see."""
        grid = self._grids[aoi_id]
        todo = todo & (np.hypot(*(grid.points - np.asarray(start, dtype=np.float64)).T) > self.visit_m)
        pts = grid.points
        c, s = math.cos(angle), math.sin(angle)
        here = (float(start[0]), float(start[1]))
        tour: list[Point2] = []
        while todo.any():
            d = pts - np.asarray(here)
            along, across = d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c
            cost = np.hypot(along, self.lane_bias * across)
            cost[~todo] = np.inf
            k = int(np.argmin(cost))
            nxt = (float(pts[k, 0]), float(pts[k, 1]))
            todo &= ~self.footprint.seen_along(here, nxt, pts)
            todo[k] = False
            tour.append(nxt)
            here = nxt
        return tour

    def sweep_time_s(self, aoi_id: str, state: PlanningState) -> float:
        """Seconds to fly what is left of the AOI's sweep, entered at its first open viewpoint."""
        todo, angle = self._open(aoi_id, state)
        pts = self._grids[aoi_id].points
        if not todo.any():
            return 0.0
        first = pts[int(np.flatnonzero(todo)[0])]
        tour = self._tour(aoi_id, (float(first[0]), float(first[1])), todo, angle)
        return max(Navigator.length(tour), self.spacing_m) / state.speed_mps
