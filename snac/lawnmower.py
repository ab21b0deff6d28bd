"""The baseline planner: boustrophedon (lawnmower) sweeps of the AOIs in a random order.

As stages (`snac.stages`): Selection `RandomOrder`, Coverage `BoustrophedonCoverage`, Navigation
the visibility-graph `Navigator`; registered as planner "lawnmower".

Our own sweep in the style of Fields2Cover (whose package cannot be installed here). The region is
rotated so the lanes run along +x, split into cells by a boustrophedon decomposition (trapezoids
between vertex heights, merged while the cross-section continues unchanged, so a notch or a fork
starts a new cell; a sliver cell already within the swath of the others' lanes is dropped), and
each cell is swept with its own parallel lanes joined end to end alternately. Lanes are clipped to the region; the joins between lanes and between cells are straight
(the planner routes those that are not free through the navigator). Where a cell has slanted sides
the lane ends follow them, so corners sharper than the swath are covered only approximately.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from mission.schema import Mission

from .navigation import SWEEP_CLEARANCE_M, Navigator
from .registry import PlannerContext, planner
from .stages import AOIVisit, StagedPlanner
from .state import PlanningState, ReplanTriggers

Point2 = tuple[float, float]
Lane = tuple[Point2, Point2]

_EPS = 1e-9


def swath_width(altitude_m: float, hfov_deg: float = 90.0, pitch_deg: float = -50.0, overlap: float = 0.1) -> float:
    """Ground width (m) seen across the flight direction at the image centre's range, times (1 - overlap).

    The optical axis, pitched `pitch_deg` below the horizon, meets flat ground at slant range
    R = h / sin(|pitch|). The image's centre row lies at planar depth R and spans R tan(hfov/2) to
    either side, all at ground level since the camera's right axis is horizontal: 2 R tan(hfov/2).
    """
    if not (math.isfinite(altitude_m) and altitude_m > 0):
        raise ValueError(f"altitude_m: expected a finite number > 0, got {altitude_m!r}")
    if not (math.isfinite(hfov_deg) and 0 < hfov_deg < 180):
        raise ValueError(f"hfov_deg: expected a number in (0, 180), got {hfov_deg!r}")
    if not (math.isfinite(pitch_deg) and -90 <= pitch_deg < 0):
        raise ValueError(f"pitch_deg: expected a number in [-90, 0) (below the horizon), got {pitch_deg!r}")
    if not (math.isfinite(overlap) and 0 <= overlap < 1):
        raise ValueError(f"overlap: expected a number in [0, 1), got {overlap!r}")
    slant = altitude_m / math.sin(math.radians(-pitch_deg))
    return 2.0 * slant * math.tan(math.radians(hfov_deg) / 2) * (1.0 - overlap)


def lane_angle(polygon: BaseGeometry | Sequence[Sequence[float]]) -> float:
    """The direction (rad, CCW from +x) of the long side of the region's minimum rotated rectangle."""
    geom = _geometry(polygon)
    if geom.is_empty:
        return 0.0
    rect = shapely.minimum_rotated_rectangle(geom)
    c = shapely.get_coordinates(rect)
    if len(c) < 2:
        return 0.0
    d = np.diff(c, axis=0)
    k = int(np.argmax(np.hypot(d[:, 0], d[:, 1])))
    return math.atan2(d[k, 1], d[k, 0]) % math.pi


def sweep_lanes(polygon: BaseGeometry | Sequence[Sequence[float]], swath_m: float, headland_m: float = 0.0,
                angle_rad: float | None = None, shift: float = 0.0) -> list[list[Lane]]:
    """The lanes of each boustrophedon cell (bottom to top across the lane direction), in world coordinates;
    `shift` (a fraction of the swath) moves every cell's lanes across, e.g. 0.5 for the gaps between them."""
    _check_swath(swath_m, headland_m)
    region = _geometry(polygon)
    if headland_m > 0 and not region.is_empty:
        region = region.buffer(-headland_m, join_style="mitre")
    if region.is_empty or region.area < _EPS:
        return []
    angle = lane_angle(region) if angle_rad is None else float(angle_rad)
    local = affinity.rotate(region, -angle, origin=(0, 0), use_radians=True)
    cells = [(cell, _cell_lanes(cell, swath_m, shift)) for cell in _cells(local)]
    dropped: set[int] = set()
    for k in sorted(range(len(cells)), key=lambda i: cells[i][0].area):  # smallest first
        # a sliver cell already within the swath of the other cells' lanes needs no lanes of its own
        others = [LineString(lane) for j, (_, lanes) in enumerate(cells) if j != k and j not in dropped
                  for lane in lanes]
        if others and cells[k][0].difference(shapely.union_all(others).buffer(swath_m / 2)).area < 1e-6:
            dropped.add(k)
    c, s = math.cos(angle), math.sin(angle)
    out: list[list[Lane]] = []
    for k, (_, lanes) in enumerate(cells):
        if k not in dropped and lanes:
            out.append([((x0 * c - y * s, x0 * s + y * c), (x1 * c - y * s, x1 * s + y * c))
                        for (x0, y), (x1, _) in lanes])
    return out


def boustrophedon(polygon: BaseGeometry | Sequence[Sequence[float]], swath_m: float, headland_m: float = 0.0,
                  angle_rad: float | None = None, start: Sequence[float] | None = None,
                  shift: float = 0.0) -> list[Point2]:
    """A lawnmower path over the polygon shrunk by the headland: lanes `swath_m` apart, joined alternately.

    The lanes run along `angle_rad` (default: `lane_angle`), clipped to the polygon; a non-convex
    polygon is split into cells, each swept in turn, nearest entry first (from `start` if given).
    An empty or degenerate polygon gives [].
    """
    cells = sweep_lanes(polygon, swath_m, headland_m, angle_rad, shift)
    if not cells:
        return []
    remaining = list(range(len(cells)))
    if start is None:  # no start: the lowest cell, entered at its first lane's start
        path: list[Point2] = list(_cell_orders(cells[0])[0])
        remaining.remove(0)
    else:
        path = []
    here = np.asarray(path[-1] if path else start[:2], dtype=float)  # type: ignore[index]
    while remaining:
        best: tuple[float, int, list[Point2]] | None = None
        for k in remaining:
            for seq in _cell_orders(cells[k]):
                d = float(np.hypot(*(np.asarray(seq[0]) - here)))
                if best is None or d < best[0] - _EPS:
                    best = (d, k, seq)
        assert best is not None
        _, k, seq = best
        remaining.remove(k)
        path.extend(seq)
        here = np.asarray(seq[-1])
    return _dedupe(path)


class RandomOrder:
    """Selection: every AOI, in a random order drawn once from `rng` (the baseline's, blind to beliefs)."""

    def __init__(self, mission: Mission, rng: np.random.Generator) -> None:
        self.order: tuple[str, ...] = tuple(mission.aois[int(i)].id for i in rng.permutation(len(mission.aois)))

    def select(self, state: PlanningState) -> list[AOIVisit]:
        """The same order every time, every AOI swept whole."""
        return [AOIVisit(a) for a in self.order]


class ListedOrder:
    """Selection: every AOI, in the mission's order (the scripted flights of the evaluations)."""

    def __init__(self, mission: Mission) -> None:
        self.order: tuple[str, ...] = tuple(a.id for a in mission.aois)

    def select(self, state: PlanningState) -> list[AOIVisit]:
        """The mission's AOIs in their listed order, each swept whole."""
        return [AOIVisit(a) for a in self.order]


class BoustrophedonCoverage:
    """Coverage: a boustrophedon sweep of each AOI outside the navigator's inflated KOZs, lanes along its long side;
    with `shift_revisits` every second sweep of an AOI flies its lanes moved by half the swath (the baseline
    re-flies the same lanes)."""

    def __init__(self, mission: Mission, navigator: Navigator, swath_m: float, revisit_discount: float = 0.5,
                 shift_revisits: bool = False) -> None:
        _check_swath(swath_m, 0.0)
        if not (math.isfinite(revisit_discount) and 0 <= revisit_discount <= 1):
            raise ValueError(f"revisit_discount: expected a number in [0, 1], got {revisit_discount!r}")
        self.swath_m = float(swath_m)
        self.revisit_discount = float(revisit_discount)
        self.shift_revisits = bool(shift_revisits)
        self._sweeps: dict[str, int] = {}
        self._regions: dict[str, tuple[BaseGeometry, float]] = {}
        self._lengths: dict[str, float] = {}
        for aoi in mission.aois:
            poly = Polygon(aoi.polygon)
            self._regions[aoi.id] = (navigator.free_part(aoi.polygon, SWEEP_CLEARANCE_M), lane_angle(poly))

    def sweep(self, aoi_id: str, start: Point2, state: PlanningState | None = None) -> list[Point2]:
        """The lawnmower path over the AOI's free part, entered at the cell end nearest `start` (blind to what
        is already seen; with `shift_revisits`, every second sweep of an AOI flies over the gaps between the lanes)."""
        region, angle = self._regions[aoi_id]
        k = self._sweeps.get(aoi_id, 0)
        self._sweeps[aoi_id] = k + 1
        shift = 0.5 * (k % 2) if self.shift_revisits else 0.0
        return boustrophedon(region, self.swath_m, angle_rad=angle, start=start, shift=shift)

    def revisit_factor(self, aoi_id: str) -> float:
        """What a further sweep of the AOI can still find relative to its belief: `revisit_discount` per sweep
        already planned (the coverage map cannot tell a second look from the first)."""
        return self.revisit_discount ** self._sweeps.get(aoi_id, 0)

    def sweep_time_s(self, aoi_id: str, state: PlanningState) -> float:
        """Seconds to fly the AOI's whole lawnmower path (computed once per AOI)."""
        if aoi_id not in self._lengths:
            region, angle = self._regions[aoi_id]
            self._lengths[aoi_id] = Navigator.length(boustrophedon(region, self.swath_m, angle_rad=angle))
        return self._lengths[aoi_id] / state.speed_mps


class LawnmowerPlanner(StagedPlanner):
    """The paper's baseline: RandomOrder + BoustrophedonCoverage + the navigator; a new plan only when one is flown."""

    def __init__(self, mission: Mission, navigator: Navigator, swath_m: float, rng: np.random.Generator) -> None:
        super().__init__(RandomOrder(mission, rng), BoustrophedonCoverage(mission, navigator, swath_m), navigator,
                         ReplanTriggers(plan_done=True))

    @property
    def order(self) -> tuple[str, ...]:
        """The AOI order drawn at construction."""
        assert isinstance(self.selection, RandomOrder)
        return self.selection.order


@planner("lawnmower")
def lawnmower(context: PlannerContext) -> LawnmowerPlanner:
    """The baseline: every AOI swept by a boustrophedon path, in a random order (seeded by `seed`)."""
    return LawnmowerPlanner(context.mission, context.navigator, context.swath_m, np.random.default_rng(context.seed))


def _check_swath(swath_m: float, headland_m: float) -> None:
    if not (math.isfinite(swath_m) and swath_m > 0):
        raise ValueError(f"swath_m: expected a finite number > 0, got {swath_m!r}")
    if not (math.isfinite(headland_m) and headland_m >= 0):
        raise ValueError(f"headland_m: expected a finite number >= 0, got {headland_m!r}")


def _geometry(polygon: BaseGeometry | Sequence[Sequence[float]]) -> BaseGeometry:
    """Polygonal geometry from a shapely geometry or a ring of points (invalid input is repaired)."""
    if isinstance(polygon, BaseGeometry):
        geom = polygon
    else:
        pts = [(float(p[0]), float(p[1])) for p in polygon]
        if len(set(pts)) < 3:
            return Polygon()
        geom = Polygon(pts)
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    parts = [g for g in getattr(geom, "geoms", [geom]) if isinstance(g, Polygon) and g.area > _EPS]
    if not parts:
        return Polygon()
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


def _cells(region: BaseGeometry) -> list[BaseGeometry]:
    """Boustrophedon cells for lanes along +x: trapezoids between vertex heights, merged upward while
    one piece continues into exactly one other across their whole shared edge."""
    ys = np.unique(np.round(shapely.get_coordinates(region)[:, 1], 9))
    if len(ys) < 2:
        return []
    keep = np.concatenate([[True], np.diff(ys) > 1e-6])
    ys = ys[keep]
    x0, _, x1, _ = region.bounds
    slabs: list[list[tuple[Polygon, tuple[float, float], tuple[float, float]]]] = []
    for lo, hi in zip(ys, ys[1:]):
        pieces = []
        cut = region.intersection(shapely.box(x0 - 1, lo, x1 + 1, hi))
        for p in getattr(cut, "geoms", [cut]):
            if isinstance(p, Polygon) and p.area > _EPS:
                c = shapely.get_coordinates(p)
                pieces.append((p, _span(c, lo), _span(c, hi)))
        slabs.append(pieces)
    parent: dict[tuple[int, int], tuple[int, int]] = {}

    def find(k: tuple[int, int]) -> tuple[int, int]:
        while parent.get(k, k) != k:
            k = parent[k]
        return k

    for s in range(len(slabs) - 1):
        lower, upper = slabs[s], slabs[s + 1]
        ups = {i: [j for j, u in enumerate(upper) if _overlap(low[2], u[1]) > 1e-6] for i, low in enumerate(lower)}
        downs = {j: [i for i in ups if j in ups[i]] for j in range(len(upper))}
        for i, js in ups.items():
            if len(js) == 1 and len(downs[js[0]]) == 1 and _same(lower[i][2], upper[js[0]][1]):
                parent[find((s + 1, js[0]))] = find((s, i))
    groups: dict[tuple[int, int], list[Polygon]] = {}
    for s, pieces in enumerate(slabs):
        for i, (p, _, _) in enumerate(pieces):
            groups.setdefault(find((s, i)), []).append(p)
    cells = [shapely.union_all(ps) for ps in groups.values()]
    cells.sort(key=lambda g: (round(g.bounds[1], 6), g.bounds[0]))
    return cells


def _span(coords: np.ndarray, y: float) -> tuple[float, float]:
    xs = coords[np.abs(coords[:, 1] - y) < 1e-6, 0]
    return (float(xs.min()), float(xs.max())) if len(xs) else (math.inf, -math.inf)


def _overlap(a: tuple[float, float], b: tuple[float, float]) -> float:
    return min(a[1], b[1]) - max(a[0], b[0])


def _same(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return abs(a[0] - b[0]) < 1e-6 and abs(a[1] - b[1]) < 1e-6


def _cell_lanes(cell: BaseGeometry, swath_m: float, shift: float = 0.0) -> list[Lane]:
    """Lanes along +x, `swath_m` apart and centred across the cell's height (moved by `shift` swaths, those
    that leave the cell dropped), clipped to the cell."""
    x0, y0, x1, y1 = cell.bounds
    h = y1 - y0
    if h < _EPS:
        return []
    n = max(1, math.ceil(h / swath_m - 1e-9))
    first = y0 + (h - (n - 1) * swath_m) / 2
    ys = [first + k * swath_m for k in range(n)]
    if shift:
        ys = [y for y in (first + (k + shift) * swath_m for k in range(-1, n + 1)) if y0 + _EPS < y < y1 - _EPS]
        ys = ys or [(y0 + y1) / 2]
    lanes: list[Lane] = []
    for y in ys:
        cut = cell.intersection(LineString([(x0 - 1, y), (x1 + 1, y)]))
        xs = [(min(a, b), max(a, b)) for g in getattr(cut, "geoms", [cut])
              if isinstance(g, LineString) and not g.is_empty
              for a, b in [(g.coords[0][0], g.coords[-1][0])]]
        for a, b in sorted(xs):
            lanes.append(((a, y), (b, y)))
    return lanes


def _cell_orders(lanes: list[Lane]) -> list[list[Point2]]:
    """The four ways to sweep a cell's lanes: from the bottom or the top, first lane either way."""
    orders = []
    for seq in (lanes, lanes[::-1]):
        for flip in (False, True):
            pts: list[Point2] = []
            for k, (a, b) in enumerate(seq):
                pts.extend((b, a) if (k % 2 == 1) != flip else (a, b))
            orders.append(pts)
    return orders


def _dedupe(path: list[Point2]) -> list[Point2]:
    out: list[Point2] = []
    for p in path:
        q = (float(p[0]), float(p[1]))
        if not out or math.dist(out[-1], q) > 1e-9:
            out.append(q)
    return out
