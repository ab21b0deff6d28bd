"""Travel times for AOI Selection: paths around the KOZs between the AOIs' entry points, and from the UAV.

An AOI's entry point is the free point (outside the inflated KOZs) of the AOI nearest its centroid. The
matrix between entry points is computed once per mission (A* on the visibility graph, one query per pair)
and cached; a replan only adds the paths from the UAV, straight where the segment is free.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

from shapely.geometry import Polygon
from shapely.ops import nearest_points

from mission.schema import Mission

from .navigation import NavigationError, Navigator

log = logging.getLogger("snac")

Point2 = tuple[float, float]

#: Length (m) charged for a path the navigator cannot find (an AOI that cannot be reached is never chosen).
UNREACHABLE_M = 1e6


class AOITravel:
    """Path lengths around the KOZs between AOI entry points (cached) and from any position."""

    def __init__(self, mission: Mission, navigator: Navigator) -> None:
        self.navigator = navigator
        self.entries: dict[str, Point2] = {}
        for aoi in mission.aois:
            poly = Polygon(aoi.polygon)
            free = navigator.free_part(aoi.polygon)
            target = poly.centroid
            if free.is_empty:
                p = target
            elif free.contains(target):
                p = target
            else:
                p = nearest_points(free, target)[0]
            self.entries[aoi.id] = (float(p.x), float(p.y))
        self._between: dict[tuple[str, str], float] = {}

    def _length(self, a: Point2, b: Point2) -> float:
        if self.navigator.segment_free(a, b):
            return math.dist(a, b)
        try:
            return Navigator.length(self.navigator.path(a, b))
        except NavigationError as exc:
            log.warning("no path from %s to %s: %s", a, b, exc)
            return UNREACHABLE_M

    def distance(self, a: str, b: str) -> float:
        """Path length (m) between the entry points of AOIs a and b (computed once)."""
        if a == b:
            return 0.0
        key = (a, b) if a < b else (b, a)
        if key not in self._between:
            self._between[key] = self._length(self.entries[key[0]], self.entries[key[1]])
        return self._between[key]

    def between(self, aoi_ids: Sequence[str], speed_mps: float) -> list[list[float]]:
        """Travel times (s) between the AOIs' entry points at `speed_mps`."""
        return [[self.distance(a, b) / speed_mps for b in aoi_ids] for a in aoi_ids]

    def from_point(self, position: Sequence[float], aoi_ids: Sequence[str], speed_mps: float) -> list[float]:
        """Travel times (s) from a position to each AOI's entry point (straight where the segment is free)."""
        here = (float(position[0]), float(position[1]))
        return [self._length(here, self.entries[a]) / speed_mps for a in aoi_ids]

    def warm(self) -> None:
        """Compute the whole matrix now (at planner construction, outside the mission's replans)."""
        ids = sorted(self.entries)
        for i, a in enumerate(ids):
            for b in ids[i + 1:]:
                self.distance(a, b)

