"""2D geometry shared by every layer: polygon checks and oriented rectangles (ENU metres)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.validation import explain_validity

Point2 = tuple[float, float]

#: Polygons with less area than this (m^2) are degenerate.
MIN_POLYGON_AREA_M2 = 1.0


def polygon_problem(points: Sequence[Sequence[float]]) -> str | None:
    """Why a ring of points is not a usable simple polygon, or None if it is one."""
    if not all(math.isfinite(float(v)) for p in points for v in p):
        return "polygon has a non-finite coordinate"
    distinct = {(float(x), float(y)) for x, y in points}
    if len(distinct) < 3:
        n = len(distinct)
        return f"degenerate polygon: {n} distinct {'vertex' if n == 1 else 'vertices'}, need at least 3"
    poly = Polygon(points)
    if poly.convex_hull.area < MIN_POLYGON_AREA_M2:
        return f"degenerate polygon: area {poly.area:.3g} m^2 (collinear or repeated vertices)"
    if not poly.is_valid:
        reason = explain_validity(poly)
        if "Self-intersection" in reason:
            return f"polygon is self-intersecting ({reason})"
        return f"invalid polygon ({reason})"
    if poly.area < MIN_POLYGON_AREA_M2:
        return f"degenerate polygon: area {poly.area:.3g} m^2 (collinear or repeated vertices)"
    return None


@dataclass(frozen=True)
class OrientedBox:
    """A rectangle of `length` along heading `yaw` (rad, CCW from +x) and `width` across it."""

    cx: float
    cy: float
    yaw: float
    length: float
    width: float

    def corners(self) -> np.ndarray:
        """The 4 corners (4 x 2), counter-clockwise."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hl, hw = self.length / 2, self.width / 2
        local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.array([self.cx, self.cy])

    def polygon(self) -> Polygon:
        return Polygon(self.corners())


def polygon_from_points(points: Sequence[Sequence[float]]) -> Polygon:
    """A shapely polygon from a list of [x, y] pairs."""
    return Polygon([(float(x), float(y)) for x, y in points])


def world_bounds(size_m: float) -> Polygon:
    """The square scene [-size/2, size/2]^2."""
    h = size_m / 2
    return shapely.box(-h, -h, h, h)
