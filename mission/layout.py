"""Procedural suburban neighbourhood: roads, lots, houses, fences, hedges, trees, parked cars.

The layout is a pure function of (seed, size): the simulator builds its meshes from it, the
scenario generator places AOIs and EOIs on it, and validation checks explicit cars against it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.strtree import STRtree

from .geometry import OrientedBox
from .vocabulary import CAR_COLORS, CAR_TYPES

#: (length, width, height) in metres of each car type; an SUV is taller and boxier.
CAR_DIMENSIONS: dict[str, tuple[float, float, float]] = {
    "sedan": (4.70, 1.84, 1.45),
    "suv": (4.85, 1.98, 1.85),
}

ROAD_WIDTH_M = 9.0
SIDEWALK_WIDTH_M = 2.0

PatchKind = Literal["road", "sidewalk", "driveway", "marking"]
BarrierKind = Literal["fence", "hedge"]

_WALL_COLORS = [(222, 208, 178), (236, 232, 222), (200, 200, 196), (232, 220, 160), (170, 196, 214),
                (168, 92, 70), (196, 170, 136), (214, 196, 204), (150, 170, 140)]
_ROOF_COLORS = [(72, 72, 78), (104, 70, 52), (150, 72, 52), (86, 94, 108), (120, 110, 98)]
_FENCE_COLORS = [(150, 112, 76), (226, 224, 216), (110, 84, 60)]
_COLOR_WEIGHTS = np.array([0.10, 0.08, 0.09, 0.09, 0.10, 0.20, 0.17, 0.17])


@dataclass(frozen=True)
class Patch:
    """A flat ground-level surface (road, sidewalk, driveway, lane marking)."""

    kind: PatchKind
    box: OrientedBox
    z: float


@dataclass(frozen=True)
class House:
    """A house: box walls on `box` (length along the ridge) and a gable roof on top."""

    id: str
    box: OrientedBox
    wall_height: float
    roof_height: float
    wall_color: tuple[int, int, int]
    roof_color: tuple[int, int, int]

    @property
    def height(self) -> float:
        return self.wall_height + self.roof_height


@dataclass(frozen=True)
class Barrier:
    """A fence or hedge: a thin box standing on the ground."""

    id: str
    kind: BarrierKind
    box: OrientedBox
    height: float
    color: tuple[int, int, int]


@dataclass(frozen=True)
class Tree:
    """A tree: a trunk and a roughly spherical canopy that may overhang cars."""

    id: str
    x: float
    y: float
    trunk_radius: float
    trunk_height: float
    canopy_radius: float
    canopy_z: float
    color: tuple[int, int, int]

    @property
    def top(self) -> float:
        return self.canopy_z + self.canopy_radius * 0.85


@dataclass(frozen=True)
class ParkingSlot:
    """A place a car can park: on a street kerb or a driveway."""

    x: float
    y: float
    yaw: float
    kind: Literal["street", "driveway"]


@dataclass(frozen=True)
class CarSpec:
    """A car in the world, generated or explicit."""

    id: str
    type: str
    color: str
    x: float
    y: float
    yaw: float

    @property
    def dimensions(self) -> tuple[float, float, float]:
        return CAR_DIMENSIONS[self.type]

    def footprint(self) -> Polygon:
        length, width, _ = self.dimensions
        return OrientedBox(self.x, self.y, self.yaw, length, width).polygon()

    @property
    def centre(self) -> tuple[float, float, float]:
        """Centre of the car's bounding box (what a report is scored against)."""
        return (self.x, self.y, self.dimensions[2] / 2)


@dataclass(frozen=True)
class Layout:
    """Everything static in a generated neighbourhood, plus its generated parked cars."""

    seed: int
    size_m: float
    patches: tuple[Patch, ...] = ()
    houses: tuple[House, ...] = ()
    barriers: tuple[Barrier, ...] = ()
    trees: tuple[Tree, ...] = ()
    slots: tuple[ParkingSlot, ...] = ()
    cars: tuple[CarSpec, ...] = ()
    free_slots: tuple[ParkingSlot, ...] = field(default=())

    @cached_property
    def _house_index(self) -> STRtree:
        return STRtree([h.box.polygon() for h in self.houses])

    def house_at(self, footprint: Polygon) -> House | None:
        """The house whose footprint intersects `footprint`, if any."""
        hits = self._house_index.query(footprint, predicate="intersects")
        return self.houses[int(hits[0])] if len(hits) else None

    @cached_property
    def _solid_index(self) -> tuple[STRtree, list[str]]:
        geoms: list[Polygon] = [h.box.polygon() for h in self.houses]
        names = [h.id for h in self.houses]
        for b in self.barriers:
            geoms.append(b.box.polygon())
            names.append(b.id)
        for t in self.trees:
            geoms.append(shapely.Point(t.x, t.y).buffer(t.trunk_radius + 0.2, quad_segs=4))
            names.append(t.id)
        return STRtree(geoms), names

    def solid_at(self, footprint: Polygon) -> str | None:
        """Id of a house, fence, hedge or tree trunk that `footprint` collides with, if any."""
        tree, names = self._solid_index
        hits = tree.query(footprint, predicate="intersects")
        return names[int(hits[0])] if len(hits) else None


def empty_layout(seed: int, size_m: float) -> Layout:
    """A bare ground plane (the world of a scenario with `generate: false`)."""
    return Layout(seed=seed, size_m=size_m)


def _road_positions(rng: np.random.Generator, lo: float, hi: float, block: tuple[float, float]) -> list[float]:
    pos = lo + rng.uniform(25.0, 60.0)
    out: list[float] = []
    while pos < hi - 25.0:
        out.append(float(pos))
        pos += ROAD_WIDTH_M + rng.uniform(*block)
    return out


def _intervals(lo: float, hi: float, roads: list[float]) -> list[tuple[float, float, bool, bool]]:
    """Spans between roads: (start, end, road before, road after), sidewalks removed."""
    edges = [(lo, False)]
    for r in roads:
        edges.append((r - ROAD_WIDTH_M / 2 - SIDEWALK_WIDTH_M, True))
        edges.append((r + ROAD_WIDTH_M / 2 + SIDEWALK_WIDTH_M, True))
    edges.append((hi, False))
    spans = []
    for (a, ra), (b, rb) in zip(edges[0::2], edges[1::2]):
        if b - a > 12.0:
            spans.append((a, b, ra, rb))
    return spans


class _Builder:
    """Accumulates layout parts with running ids."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.patches: list[Patch] = []
        self.houses: list[House] = []
        self.barriers: list[Barrier] = []
        self.trees: list[Tree] = []
        self.slots: list[ParkingSlot] = []
        self.aprons: list[Polygon] = []

    def pick(self, options: list[tuple[int, int, int]]) -> tuple[int, int, int]:
        return options[int(self.rng.integers(len(options)))]

    def tree(self, x: float, y: float, big: bool = False) -> None:
        r = self.rng.uniform(3.0, 5.5) if big else self.rng.uniform(2.0, 4.2)
        trunk_h = self.rng.uniform(2.6, 4.5)
        g = self.rng.uniform(0.75, 1.15)
        color = (int(58 * g), int(112 * g), int(44 * g))
        self.trees.append(Tree(f"t{len(self.trees) + 1:03d}", float(x), float(y), float(self.rng.uniform(0.15, 0.3)),
                               float(trunk_h), float(r), float(trunk_h + 0.6 * r), color))


def _lot(b: _Builder, origin: np.ndarray, eu: np.ndarray, ev: np.ndarray, frontage: float, depth: float) -> None:
    """Fill one lot, given its front-left corner, frontage axis `eu` and inward axis `ev`."""
    rng = b.rng
    yaw_u = math.atan2(eu[1], eu[0])

    def at(u: float, v: float) -> np.ndarray:
        return origin + u * eu + v * ev

    def box(u0: float, u1: float, v0: float, v1: float) -> OrientedBox:
        c = at((u0 + u1) / 2, (v0 + v1) / 2)
        return OrientedBox(float(c[0]), float(c[1]), yaw_u, u1 - u0, v1 - v0)

    if rng.random() < 0.1 or depth < 22 or frontage < 16.5:  # an open lawn, perhaps with trees
        for _ in range(int(rng.integers(0, 3))):
            p = at(rng.uniform(3, frontage - 3), rng.uniform(3, depth - 3))
            b.tree(p[0], p[1], big=True)
        return
    setback = rng.uniform(6.0, 10.0)
    w = rng.uniform(9.0, min(16.0, frontage - 6.2))
    dd = rng.uniform(8.0, max(8.5, min(14.0, depth - setback - 4.0)))
    left = rng.random() < 0.5
    if left:
        du0, hu0 = 0.8, rng.uniform(5.0, frontage - w - 0.8)
    else:
        du0, hu0 = frontage - 4.4, rng.uniform(0.8, frontage - 4.6 - w)
    storeys = 1 if rng.random() < 0.55 else 2
    wall_h = (3.1 if storeys == 1 else 5.9) + rng.uniform(0.0, 0.5)
    hb = box(hu0, hu0 + w, setback, setback + dd)
    if w < dd:  # the ridge runs along the longer side
        hb = OrientedBox(hb.cx, hb.cy, hb.yaw + math.pi / 2, hb.width, hb.length)
    b.houses.append(House(f"h{len(b.houses) + 1:03d}", hb, float(wall_h), float(rng.uniform(1.4, 3.4)),
                          b.pick(_WALL_COLORS), b.pick(_ROOF_COLORS)))
    drive_len = min(setback + dd * 0.6, depth - 1.0)
    b.patches.append(Patch("driveway", box(du0, du0 + 3.6, 0.0, drive_len), 0.03))
    b.aprons.append(box(du0 - 1.0, du0 + 4.6, -SIDEWALK_WIDTH_M - 3.5, 0.5).polygon())
    yaw_v = math.atan2(ev[1], ev[0]) + (math.pi if rng.random() < 0.5 else 0.0)
    for vc in (3.1, 8.6):
        if vc + 2.6 <= drive_len:
            c = at(du0 + 1.8, vc)
            b.slots.append(ParkingSlot(float(c[0]), float(c[1]), float(yaw_v), "driveway"))
    if rng.random() < 0.65:  # back-yard boundary: fence or hedge
        hedge = rng.random() < 0.4
        thick = 0.8 if hedge else 0.12
        height = rng.uniform(1.2, 2.0) if hedge else rng.uniform(1.4, 1.8)
        color = (46, 96, 40) if hedge else b.pick(_FENCE_COLORS)
        kind: BarrierKind = "hedge" if hedge else "fence"
        back = box(0.3, frontage - 0.3, depth - 0.3 - thick, depth - 0.3)
        side = box(0.3, 0.3 + thick, setback + dd + 1.0, depth - 0.3 - thick)
        for bb in (back, side):
            if max(bb.length, bb.width) > 1.0 and min(bb.length, bb.width) > 0.05:
                b.barriers.append(Barrier(f"b{len(b.barriers) + 1:03d}", kind, bb, float(height), color))
    house_poly = hb.polygon().buffer(1.2)
    drive_poly = box(du0, du0 + 3.6, 0.0, drive_len).polygon()
    back_yard = setback + dd + 2.0  # a shallow lot leaves none: the tree stands at its back line
    wanted = [(rng.uniform(1.5, frontage - 1.5), rng.uniform(back_yard, max(back_yard, depth - 2.0)))
              for _ in range(int(rng.integers(0, 3)))]
    if rng.random() < 0.45:
        wanted.append((rng.uniform(1.5, frontage - 1.5), rng.uniform(1.5, max(1.6, setback - 1.5))))
    for u, v in wanted:
        p = at(u, v)
        pt = shapely.Point(p[0], p[1])
        if not house_poly.contains(pt) and drive_poly.distance(pt) > 0.6:
            b.tree(p[0], p[1])


def generate_layout(seed: int, size_m: float = 500.0) -> Layout:
    """The neighbourhood of world seed `seed`: deterministic for (seed, size_m)."""
    rng = np.random.default_rng([seed, 0x1A70])
    b = _Builder(rng)
    h = size_m / 2
    xs = _road_positions(rng, -h, h, (95.0, 135.0))
    ys = _road_positions(rng, -h, h, (68.0, 100.0))
    roads: list[OrientedBox] = []
    for x in xs:
        roads.append(OrientedBox(x, 0.0, math.pi / 2, size_m, ROAD_WIDTH_M))
    for y in ys:
        roads.append(OrientedBox(0.0, y, 0.0, size_m, ROAD_WIDTH_M))
    for r in roads:
        b.patches.append(Patch("road", r, 0.01))
    for r, crossings in [(r, ys) for r in roads[:len(xs)]] + [(r, xs) for r in roads[len(xs):]]:
        # sidewalks on both sides, interrupted where a crossing road passes
        off = ROAD_WIDTH_M / 2 + SIDEWALK_WIDTH_M / 2
        ux, uy = math.cos(r.yaw), math.sin(r.yaw)
        nx, ny = -uy, ux
        cuts = [(-h, -h)] + [(c - ROAD_WIDTH_M / 2, c + ROAD_WIDTH_M / 2) for c in sorted(crossings)] + [(h, h)]
        for (_, a), (b_, _) in zip(cuts, cuts[1:]):
            if b_ - a < 0.5:
                continue
            mid = (a + b_) / 2
            cx, cy = (r.cx, mid) if abs(ux) < 0.5 else (mid, r.cy)  # roads are axis-aligned
            for sgn in (-1, 1):
                b.patches.append(Patch("sidewalk", OrientedBox(cx + sgn * off * nx, cy + sgn * off * ny, r.yaw,
                                                               b_ - a, SIDEWALK_WIDTH_M), 0.06))
    # centre-line dashes, skipping intersections
    crossings_x, crossings_y = np.array(xs), np.array(ys)
    for x in xs:
        for y0 in np.arange(-h + 2.0, h - 2.0, 9.0):
            if np.all(np.abs(crossings_y - (y0 + 1.5)) > ROAD_WIDTH_M / 2 + 2):
                b.patches.append(Patch("marking", OrientedBox(x, float(y0 + 1.5), math.pi / 2, 3.0, 0.18), 0.02))
    for y in ys:
        for x0 in np.arange(-h + 2.0, h - 2.0, 9.0):
            if np.all(np.abs(crossings_x - (x0 + 1.5)) > ROAD_WIDTH_M / 2 + 2):
                b.patches.append(Patch("marking", OrientedBox(float(x0 + 1.5), y, 0.0, 3.0, 0.18), 0.02))

    for (x0, x1, rl, rr) in _intervals(-h, h, xs):
        for (y0, y1, rb, rt) in _intervals(-h, h, ys):
            _block(b, x0, x1, y0, y1, rl, rr, rb, rt)

    _street_trees_and_slots(b, roads, h)
    slots = tuple(b.slots)
    cars, free = _park_cars(rng, slots)
    return Layout(seed=seed, size_m=size_m, patches=tuple(b.patches), houses=tuple(b.houses),
                  barriers=tuple(b.barriers), trees=tuple(b.trees), slots=slots, cars=cars, free_slots=free)


def _block(b: _Builder, x0: float, x1: float, y0: float, y1: float,
           road_left: bool, road_right: bool, road_bottom: bool, road_top: bool) -> None:
    """Split a block into one or two rows of lots facing its long sides' roads."""
    wide = (x1 - x0) >= (y1 - y0)
    if wide:
        length, across = x1 - x0, y1 - y0
        fronts = [(road_bottom, np.array([x0, y0]), np.array([1.0, 0.0]), np.array([0.0, 1.0])),
                  (road_top, np.array([x1, y1]), np.array([-1.0, 0.0]), np.array([0.0, -1.0]))]
    else:
        length, across = y1 - y0, x1 - x0
        fronts = [(road_left, np.array([x0, y1]), np.array([0.0, -1.0]), np.array([1.0, 0.0])),
                  (road_right, np.array([x1, y0]), np.array([0.0, 1.0]), np.array([-1.0, 0.0]))]
    rows = [f for f in fronts if f[0]]
    if not rows:
        rows = [fronts[0]]
    depth = across / len(rows)
    for _, origin, eu, ev in rows:
        u = 0.0
        while u < length - 1.0:
            f = b.rng.uniform(18.0, 28.0)
            if length - (u + f) < 14.0:
                f = length - u
            _lot(b, origin + u * eu, eu, ev, f, depth)
            u += f


def _street_trees_and_slots(b: _Builder, roads: list[OrientedBox], h: float) -> None:
    """Kerb-side parking slots and street trees along every road."""
    rng = b.rng
    road_polys = [r.polygon() for r in roads]
    aprons = STRtree(b.aprons) if b.aprons else None
    for i, r in enumerate(roads):
        ux, uy = math.cos(r.yaw), math.sin(r.yaw)
        nx, ny = -uy, ux
        others = [p for j, p in enumerate(road_polys) if j != i]
        for sgn in (-1.0, 1.0):
            lane = ROAD_WIDTH_M / 2 - 1.2
            for s in np.arange(-h + 8.0, h - 8.0, 6.6):
                cx, cy = r.cx + s * ux + sgn * lane * nx, r.cy + s * uy + sgn * lane * ny
                fp = OrientedBox(cx, cy, r.yaw, 5.0, 2.1).polygon()
                if any(fp.distance(o) < 5.0 for o in others):
                    continue
                if aprons is not None and len(aprons.query(fp, predicate="intersects")):
                    continue
                yaw = r.yaw if sgn > 0 else r.yaw + math.pi
                b.slots.append(ParkingSlot(float(cx), float(cy), float(yaw), "street"))
            walk = ROAD_WIDTH_M / 2 + SIDEWALK_WIDTH_M / 2
            s = -h + rng.uniform(5.0, 20.0)
            while s < h - 5.0:
                if rng.random() < 0.45:
                    tx, ty = r.cx + s * ux + sgn * walk * nx, r.cy + s * uy + sgn * walk * ny
                    pt = shapely.Point(tx, ty)
                    if all(o.distance(pt) > 4.0 for o in others) and (
                            aprons is None or not len(aprons.query(pt.buffer(1.0), predicate="intersects"))):
                        b.tree(tx, ty, big=True)
                s += rng.uniform(12.0, 26.0)


def _park_cars(rng: np.random.Generator, slots: tuple[ParkingSlot, ...]) -> tuple[tuple[CarSpec, ...], tuple[ParkingSlot, ...]]:
    """Fill a random subset of the slots with cars of random type and colour."""
    cars: list[CarSpec] = []
    free: list[ParkingSlot] = []
    p = _COLOR_WEIGHTS / _COLOR_WEIGHTS.sum()
    for s in slots:
        occupancy = 0.3 if s.kind == "driveway" else 0.045
        if rng.random() < occupancy:
            t = CAR_TYPES[0] if rng.random() < 0.6 else CAR_TYPES[1]
            c = CAR_COLORS[int(rng.choice(len(CAR_COLORS), p=p))]
            jitter = rng.normal(0.0, 0.15, size=2)
            cars.append(CarSpec(f"c{len(cars) + 1:03d}", t, c, s.x + float(jitter[0]), s.y + float(jitter[1]),
                                s.yaw + float(rng.normal(0.0, 0.03))))
        else:
            free.append(s)
    return tuple(cars), tuple(free)
