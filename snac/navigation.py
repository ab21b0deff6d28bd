"""Navigation: a visibility graph over the margin-inflated KOZs and obstacles, searched with A*.

The KOZ polygons (and any static obstacle polygons at flight altitude) are inflated by a safety
margin and merged (`unary_union`) before the graph is built, so KOZs that touch or overlap form one
obstacle. Nodes are the convex corners of the merged obstacles (exterior rings and the rings of
holes the union may create); an edge joins two nodes when their segment does not cross the interior
of an obstacle (shrunk by 1 um, so rounding never blocks a segment along a boundary) and is tangent to the obstacles at both ends (the reduced visibility graph, which
holds every shortest path). Per query only the start and the goal are connected to the graph.

Points in the margin (inside the inflated obstacles but outside the true polygons):
- a start there (the UAV after a disturbance) first leaves the margin straight to the nearest free
  point whose segment does not enter a true KOZ; a start inside a true KOZ leaves it straight to the
  nearest free point (the shortest way out), with a warning;
- a goal there is moved to the nearest free point (`nearest_free`); the path then ends at the moved
  goal and a warning is logged. A goal inside a true KOZ or obstacle raises `NavigationError`.
Regions fully enclosed by KOZs (holes of the union) are reachable only from inside themselves.
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Sequence

import networkx as nx
import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon
from shapely.strtree import STRtree

if TYPE_CHECKING:
    from mission.schema import Mission

log = logging.getLogger(__name__)

Point2 = tuple[float, float]
Ring2 = Sequence[Sequence[float]]

_INTERIORS_MEET = "T********"  # DE-9IM: the interiors of the obstacle and the segment intersect
_NUDGE_M = (0.05, 0.2, 0.5)  # how far a point on the inflated boundary is pushed out to be surely free
_BOUNDARY_SAMPLE_M = 1.0
_SIMPLIFY_M = 1e-7  # tolerance for cleaning the union's vertices
_GRAZE_M = 1e-6  # a segment may come this close inside an inflated obstacle's boundary  # spacing of the candidate exit points along the inflated boundary
_START, _GOAL = "__start__", "__goal__"
#: How far the regions a coverage stage sweeps keep outside the inflated obstacles, so that lane ends and
#: viewpoints are surely free (`Navigator.free_part`).
SWEEP_CLEARANCE_M = 0.05


class NavigationError(ValueError):
    """No path: the goal is inside a KOZ or obstacle, unreachable, or outside the bounds."""


@dataclass(frozen=True)
class _Region:
    """The connected part of the free plane a point lies in: outside everything, or a hole."""

    hole: int | None  # index into Navigator._holes, None = the unbounded outside

    def describe(self, nav: Navigator) -> str:
        if self.hole is None:
            return "the open area"
        return f"an area enclosed by {', '.join(nav._hole_names[self.hole])}"


class Navigator:
    """Shortest collision-free 2D paths around margin-inflated KOZs and obstacles (ENU metres).

    `join` picks the buffer corners: "mitre" (exact offset edges, corners bevelled at
    `mitre_limit` x margin) or "round" (arcs of about `quad_segs` chords per quarter circle,
    circumscribed so the chords keep the full margin; straight sides then get 1.05 x margin at 4).
    Both contain the true round-cornered margin.
    """

    def __init__(self, kozs: Sequence[Ring2], margin_m: float = 5.0, obstacles: Sequence[Ring2] = (),
                 bounds: tuple[float, float, float, float] | None = None, *,
                 koz_ids: Sequence[str] | None = None, join: Literal["mitre", "round"] = "mitre",
                 mitre_limit: float = 2.0, quad_segs: int = 4) -> None:
        if not (math.isfinite(margin_m) and margin_m >= 0):
            raise ValueError(f"margin_m: expected a finite number >= 0, got {margin_m!r}")
        if join not in ("mitre", "round"):
            raise ValueError(f"join: expected 'mitre' or 'round', got {join!r}")
        if join == "round" and quad_segs < 2:
            raise ValueError(f"quad_segs: expected an integer >= 2, got {quad_segs!r}")
        if koz_ids is not None and len(koz_ids) != len(kozs):
            raise ValueError(f"koz_ids: expected {len(kozs)} ids (one per KOZ), got {len(koz_ids)}")
        if bounds is not None:
            if len(bounds) != 4 or not all(math.isfinite(float(b)) for b in bounds) \
                    or not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
                raise ValueError(f"bounds: expected finite (xmin, ymin, xmax, ymax) with min < max, got {bounds!r}")
            bounds = (float(bounds[0]), float(bounds[1]), float(bounds[2]), float(bounds[3]))
        self.margin_m = float(margin_m)
        self.bounds = bounds
        names = list(koz_ids) if koz_ids is not None else [f"KOZ {i}" for i in range(len(kozs))]
        names += [f"obstacle {i}" for i in range(len(obstacles))]
        self._true = [_polygon(ring, name) for ring, name in zip([*kozs, *obstacles], names)]
        self._names = names
        self._true_tree = STRtree(self._true)
        shapely.prepare(self._true)

        inflated = [_inflate(p, self.margin_m, join, mitre_limit, quad_segs) for p in self._true]
        # simplifying by 0.1 um drops the near-collinear and near-duplicate vertices a union leaves behind
        merged = shapely.union_all(inflated).simplify(_SIMPLIFY_M) if inflated else Polygon()
        self._parts: list[Polygon] = [shapely.orient_polygons(g) for g in _polygons(merged)]
        self.inflated: Polygon | MultiPolygon = MultiPolygon(self._parts) if len(self._parts) != 1 else self._parts[0]
        shapely.prepare(self.inflated)
        self._keep_out: dict[float, shapely.Geometry] = {}  # by clearance, for `free_part`
        # segments are tested against the obstacles shrunk by 1 um, so that running along (or grazing) an
        # obstacle's boundary is free whatever the rounding, while any real cut through it is not
        blockers = [p.buffer(-_GRAZE_M, join_style="mitre") for p in self._parts]
        self._blockers = np.asarray([b for b in blockers if not b.is_empty], dtype=object)
        self._tree = STRtree(self._blockers)
        shapely.prepare(self._blockers)
        # holes of the union: free regions enclosed by obstacles, with the names of what encloses them
        self._holes: list[Polygon] = []
        self._hole_names: list[list[str]] = []
        for part in self._parts:
            for ring in part.interiors:
                hole = Polygon(ring)
                self._holes.append(hole)
                walls = set(self._true_tree.query(part, predicate="intersects").tolist())
                near = self._true_tree.query(hole.buffer(self.margin_m + 1e-6), predicate="intersects")
                self._hole_names.append([names[int(i)] for i in sorted(near) if int(i) in walls])
        self._graph, self._xy = self._build_graph()
        self._lock = threading.Lock()

    @classmethod
    def for_mission(cls, mission: Mission, margin_m: float = 5.0, obstacles: Sequence[Ring2] = (),
                    bounds: tuple[float, float, float, float] | None = None) -> Navigator:
        """A navigator around the mission's KOZs, naming them by their ids in errors."""
        return cls([k.polygon for k in mission.kozs], margin_m, obstacles, bounds,
                   koz_ids=[k.id for k in mission.kozs])

    # ------------------------------------------------------------------ graph
    def _build_graph(self) -> tuple[nx.Graph, np.ndarray]:
        """Nodes at the convex corners of the merged obstacles; edges between mutually visible, tangent pairs."""
        xy, prev, nxt = [], [], []
        for part in self._parts:
            for ring in (part.exterior, *part.interiors):
                c = np.asarray(ring.coords)[:-1]
                p, n = np.roll(c, 1, axis=0), np.roll(c, -1, axis=0)
                # rings are oriented with the obstacle on the left: a left turn is a convex obstacle corner
                turn = (c[:, 0] - p[:, 0]) * (n[:, 1] - c[:, 1]) - (c[:, 1] - p[:, 1]) * (n[:, 0] - c[:, 0])
                keep = turn > 1e-9
                xy.append(c[keep]), prev.append(p[keep]), nxt.append(n[keep])
        g = nx.Graph()
        if not xy or sum(len(a) for a in xy) == 0:
            return g, np.zeros((0, 2))
        v, pv, nv = np.concatenate(xy), np.concatenate(prev), np.concatenate(nxt)
        if self.bounds is not None:
            inside = self._in_bounds_mask(v)
            v, pv, nv = v[inside], pv[inside], nv[inside]
        self._prev, self._next = pv, nv
        for i, (x, y) in enumerate(v):
            g.add_node(i, xy=(float(x), float(y)))
        n = len(v)
        if n < 2:
            return g, v
        i, j = np.triu_indices(n, k=1)
        ok = self._tangent(v, i, v[j]) & self._tangent(v, j, v[i])
        i, j = i[ok], j[ok]
        free = self._segments_free(v[i], v[j])
        i, j = i[free], j[free]
        d = np.hypot(*(v[i] - v[j]).T)
        g.add_weighted_edges_from(zip(i.tolist(), j.tolist(), d.tolist()))
        return g, v

    def _tangent(self, v: np.ndarray, i: np.ndarray, towards: np.ndarray) -> np.ndarray:
        """Whether the line from node i towards the point `towards` leaves node i's obstacle corner on one side."""
        d = towards - v[i]
        a, b = self._prev[i] - v[i], self._next[i] - v[i]
        ca = d[:, 0] * a[:, 1] - d[:, 1] * a[:, 0]
        cb = d[:, 0] * b[:, 1] - d[:, 1] * b[:, 0]
        return ca * cb >= -1e-9 * (np.abs(ca) + np.abs(cb) + 1.0)

    def _segments_free(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Vectorised: which segments a[k] -> b[k] stay out of the interior of every inflated obstacle."""
        free = np.ones(len(a), dtype=bool)
        if not len(a) or not len(self._blockers):
            return free
        segs = shapely.linestrings(np.stack([a, b], axis=1))
        si, _ = self._tree.query(segs, predicate="intersects")
        free[si] = False
        return free

    def _in_bounds_mask(self, pts: np.ndarray) -> np.ndarray:
        if self.bounds is None:
            return np.ones(len(pts), dtype=bool)
        x0, y0, x1, y1 = self.bounds
        e = 1e-9
        return (pts[:, 0] >= x0 - e) & (pts[:, 0] <= x1 + e) & (pts[:, 1] >= y0 - e) & (pts[:, 1] <= y1 + e)

    # ------------------------------------------------------------------ predicates
    def is_free(self, point: Sequence[float]) -> bool:
        """Whether the point is inside the bounds and outside every inflated obstacle (a boundary is free)."""
        p = _xy(point)
        if not self._in_bounds_mask(np.array([p]))[0]:
            return False
        return not self.inflated.contains(Point(p))

    def segment_free(self, a: Sequence[float], b: Sequence[float]) -> bool:
        """Whether the segment a-b stays inside the bounds and out of every inflated obstacle's interior."""
        pa, pb = _xy(a), _xy(b)
        if not self._in_bounds_mask(np.array([pa, pb])).all():
            return False
        return bool(self._segments_free(np.array([pa]), np.array([pb]))[0])

    def koz_at(self, point: Sequence[float]) -> str | None:
        """The name of the true KOZ or obstacle covering the point, or None."""
        pt = Point(_xy(point))
        for k in self._true_tree.query(pt, predicate="intersects"):
            return self._names[int(k)]
        return None

    @staticmethod
    def length(path: Sequence[Sequence[float]]) -> float:
        """The length of a polyline (m)."""
        if len(path) < 2:
            return 0.0
        p = np.asarray(path, dtype=float)[:, :2]
        return float(np.hypot(*np.diff(p, axis=0).T).sum())

    # ------------------------------------------------------------------ margin handling
    def nearest_free(self, point: Sequence[float]) -> Point2:
        """The point itself when free, else the nearest free point (on the inflated boundary, nudged out)."""
        p = _xy(point)
        if self.bounds is not None and not self._in_bounds_mask(np.array([p]))[0]:
            raise NavigationError(f"point ({p[0]:.2f}, {p[1]:.2f}) is outside the bounds {self.bounds}")
        if self.is_free(p):
            return p
        for q in self._exit_candidates(p, avoid_true=False):
            return q
        raise NavigationError(f"no free point near ({p[0]:.2f}, {p[1]:.2f}) inside the bounds {self.bounds}")

    def _exit_candidates(self, p: Point2, avoid_true: bool):
        """Free points just outside the inflated boundary, nearest first; with `avoid_true`, only those
        whose straight segment from p does not enter a true KOZ or obstacle."""
        pt = Point(p)
        part = next((q for q in self._parts if q.contains(pt)), None)
        if part is None:
            return
        rings = [part.exterior, *part.interiors]
        cands = [np.asarray(shapely.shortest_line(r, pt).coords[0]) for r in rings]
        for r in rings:
            n = max(4, int(math.ceil(r.length / _BOUNDARY_SAMPLE_M)))
            samples = shapely.line_interpolate_point(r, np.linspace(0.0, r.length, n, endpoint=False))
            cands.extend(shapely.get_coordinates(samples))
        c = np.asarray(cands, dtype=float).reshape(-1, 2)
        c = c[np.argsort(np.hypot(*(c - np.asarray(p)).T), kind="stable")]
        origin = np.asarray(p)
        for q in c:
            d = q - origin
            dist = float(np.hypot(*d))
            if dist < 1e-12:
                continue
            u = d / dist
            for nudge in _NUDGE_M:
                q2 = (float(q[0] + u[0] * nudge), float(q[1] + u[1] * nudge))
                if not self.is_free(q2):
                    continue
                if avoid_true and self._enters_true(p, q2):
                    break
                yield q2
                break

    def _enters_true(self, a: Point2, b: Point2) -> bool:
        """Whether segment a-b meets the interior of a true KOZ or obstacle."""
        seg = LineString([a, b])
        idx = self._true_tree.query(seg, predicate="intersects")
        return any(self._true[int(k)].relate_pattern(seg, _INTERIORS_MEET) for k in idx)

    def _region(self, p: Point2) -> _Region:
        pt = Point(p)
        best, area = None, math.inf
        for k, hole in enumerate(self._holes):
            if hole.area < area and hole.covers(pt):
                best, area = k, hole.area
        return _Region(best)

    # ------------------------------------------------------------------ queries
    def path(self, start: Sequence[float], goal: Sequence[float]) -> list[Point2]:
        """The shortest free path from start to goal: start first, goal last, a straight line when free.

        A start in the margin first leaves it straight (see the module docstring); a goal in the margin
        is replaced by `nearest_free(goal)`, which then ends the path (a warning is logged). Raises
        NavigationError when the goal is inside a true KOZ/obstacle, outside the bounds, or unreachable.
        """
        s, g = _xy(start), _xy(goal)
        for name, p in (("start", s), ("goal", g)):
            if not self._in_bounds_mask(np.array([p]))[0]:
                raise NavigationError(f"{name} ({p[0]:.2f}, {p[1]:.2f}) is outside the bounds {self.bounds}")
        inside = self.koz_at(g)
        if inside is not None:
            raise NavigationError(f"goal ({g[0]:.2f}, {g[1]:.2f}) is inside {inside}")
        if not self.is_free(g):
            moved = self.nearest_free(g)
            log.warning("goal (%.2f, %.2f) lies within the %.1f m margin; moved to the nearest free point "
                        "(%.2f, %.2f)", g[0], g[1], self.margin_m, moved[0], moved[1])
            g = moved
        goal_region = self._region(g)
        prefix = [s]
        if not self.is_free(s):
            pt = Point(s)
            inside_koz = [self._names[int(k)] for k in self._true_tree.query(pt, predicate="within")]
            if inside_koz:
                log.warning("start (%.2f, %.2f) is inside %s; leaving it by the shortest way", s[0], s[1],
                            inside_koz[0])
            exit_point = None  # the nearest exit into the goal's region, else the nearest exit
            for e in self._exit_candidates(s, avoid_true=not inside_koz):
                if exit_point is None:
                    exit_point = e
                if self._region(e) == goal_region:
                    exit_point = e
                    break
            if exit_point is None:
                raise NavigationError(f"start ({s[0]:.2f}, {s[1]:.2f}) is in the margin and no straight exit "
                                      "avoids the KOZs")
            prefix.append(exit_point)
            s = exit_point
        if s == g:
            return prefix if len(prefix) > 1 else [s, g]
        start_region = self._region(s)
        if start_region != goal_region:
            raise NavigationError(f"goal ({g[0]:.2f}, {g[1]:.2f}) is unreachable from ({s[0]:.2f}, {s[1]:.2f}): "
                                  f"the goal is in {goal_region.describe(self)}, the start in "
                                  f"{start_region.describe(self)}")
        if self.segment_free(s, g):
            return [*prefix, g]
        return [*prefix[:-1], *self._search(s, g)]

    def _search(self, s: Point2, g: Point2) -> list[Point2]:
        """A* over the static graph with s and g connected to the nodes they see."""
        v = self._xy
        with self._lock:
            graph = self._graph
            added: list[str] = []
            try:
                for key, p in ((_START, s), (_GOAL, g)):
                    graph.add_node(key, xy=p)
                    added.append(key)
                    if len(v):
                        idx = np.arange(len(v))
                        pp = np.broadcast_to(np.asarray(p, dtype=float), v.shape)
                        ok = self._tangent(v, idx, pp)
                        idx = idx[ok]
                        free = self._segments_free(np.broadcast_to(np.asarray(p), (len(idx), 2)), v[idx])
                        idx = idx[free]
                        d = np.hypot(*(v[idx] - np.asarray(p)).T)
                        graph.add_weighted_edges_from((key, int(k), float(w)) for k, w in zip(idx, d))
                xy = nx.get_node_attributes(graph, "xy")

                def h(a: object, b: object) -> float:
                    pa, pb = xy[a], xy[b]
                    return math.hypot(pa[0] - pb[0], pa[1] - pb[1])

                try:
                    nodes = nx.astar_path(graph, _START, _GOAL, heuristic=h, weight="weight")
                except nx.NetworkXNoPath:
                    raise NavigationError(f"goal ({g[0]:.2f}, {g[1]:.2f}) is unreachable from "
                                          f"({s[0]:.2f}, {s[1]:.2f}): the obstacles and bounds cut it off") from None
                return [s, *(xy[n] for n in nodes[1:-1]), g]
            finally:
                graph.remove_nodes_from(added)

    def free_part(self, ring: Ring2, clearance_m: float = 0.0) -> shapely.Geometry:
        """The part of a polygon outside the inflated obstacles grown by `clearance_m` (mitred), e.g. what a
        coverage stage may sweep so that its points are surely free."""
        if clearance_m not in self._keep_out:
            self._keep_out[clearance_m] = (Polygon() if self.inflated.is_empty else
                                           self.inflated.buffer(clearance_m, join_style="mitre") if clearance_m > 0
                                           else self.inflated)
        return Polygon(ring).difference(self._keep_out[clearance_m])

    @property
    def inflated_parts(self) -> tuple[Polygon, ...]:
        """The merged inflated obstacles, one polygon each (holes are enclosed free regions)."""
        return tuple(self._parts)

    @property
    def node_count(self) -> int:
        """Number of nodes in the static visibility graph."""
        return self._graph.number_of_nodes()

    @property
    def edge_count(self) -> int:
        """Number of edges in the static visibility graph."""
        return self._graph.number_of_edges()


def _xy(point: Sequence[float]) -> Point2:
    if len(point) < 2:
        raise ValueError(f"expected an (x, y) point, got {point!r}")
    x, y = float(point[0]), float(point[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"expected a finite (x, y) point, got {point!r}")
    return (x, y)


def _polygon(ring: Ring2, name: str) -> Polygon:
    try:
        poly = Polygon([(float(p[0]), float(p[1])) for p in ring])
    except (TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"{name}: expected a ring of (x, y) points ({exc})") from None
    if len(ring) < 3 or not poly.is_valid or poly.area <= 0:
        raise ValueError(f"{name}: expected a valid simple polygon with 3+ vertices and positive area")
    return poly


def _inflate(poly: Polygon, margin: float, join: str, mitre_limit: float, quad_segs: int) -> Polygon:
    if margin == 0:
        return poly
    if join == "mitre":
        return poly.buffer(margin, join_style="mitre", mitre_limit=mitre_limit)
    # GEOS splits an arc into round(angle / (pi/2q)) chords, so a chord spans up to 1.5 pi/2q and its
    # middle lies cos(3 pi / 8q) of the radius out: circumscribe so the chords keep the full margin
    r = margin / math.cos(3 * math.pi / (8 * quad_segs))
    return poly.buffer(r, quad_segs=quad_segs).simplify(0.0)


def _polygons(geom: shapely.Geometry) -> list[Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon) and not g.is_empty]
