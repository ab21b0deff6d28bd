"""Triangle-soup meshes of a resolved world: per-triangle colour, object id and object table."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from mission.geometry import OrientedBox
from mission.layout import CarSpec, Layout
from mission.vocabulary import PAINT_RGB
from mission.world import ResolvedWorld

#: How far (m) the grass plane extends beyond the world on every side, for a natural horizon.
GROUND_SKIRT_M = 1500.0

_PATCH_RGB = {"road": (70, 72, 76), "sidewalk": (168, 166, 160), "driveway": (128, 124, 118),
              "marking": (222, 214, 170)}
_GLASS_RGB = (38, 46, 58)
_TYRE_RGB = (24, 24, 24)
_TRUNK_RGB = (92, 70, 50)


@dataclass(frozen=True)
class SceneObject:
    """One instance in the segmentation image: its id, name (car id, house id...) and kind."""

    id: int
    name: str
    kind: str


@dataclass(frozen=True)
class SceneMesh:
    """The world as triangles: `triangles` (M x 3 x 3, float32), with colour (M x 3, 0-1) and object id."""

    triangles: np.ndarray
    colors: np.ndarray
    object_ids: np.ndarray
    objects: tuple[SceneObject, ...]

    @property
    def normals(self) -> np.ndarray:
        """Unit face normals (M x 3), from the counter-clockwise winding (outward)."""
        t = self.triangles.astype(np.float64)
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        return (n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)).astype(np.float32)

    def object_by_name(self) -> dict[str, SceneObject]:
        return {o.name: o for o in self.objects}

    def kinds(self) -> np.ndarray:
        """Kind name of each object id (index = id; id 0 is 'none')."""
        out = np.empty(len(self.objects) + 1, dtype=object)
        out[0] = "none"
        for o in self.objects:
            out[o.id] = o.kind
        return out


def _prism(bottom: np.ndarray, top: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Side and top triangles of a prism over two CCW quads (4 x 3 each): (8, 3, 3), (2, 3, 3)."""
    sides = []
    for i in range(4):
        j = (i + 1) % 4
        sides.append([bottom[i], bottom[j], top[j]])
        sides.append([bottom[i], top[j], top[i]])
    tops = [[top[0], top[1], top[2]], [top[0], top[2], top[3]]]
    return np.array(sides), np.array(tops)


def _rect(cx: float, cy: float, yaw: float, length: float, width: float, z: float,
          dx: float = 0.0) -> np.ndarray:
    """CCW corners (4 x 3) of a rectangle at height z, shifted `dx` along its heading."""
    box = OrientedBox(cx + dx * math.cos(yaw), cy + dx * math.sin(yaw), yaw, length, width)
    c = box.corners()[[2, 3, 0, 1]]  # start at (-l/2, -w/2), go CCW
    return np.column_stack([c, np.full(4, z)])


class _Builder:
    def __init__(self) -> None:
        self.tris: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.ids: list[np.ndarray] = []
        self.objects: list[SceneObject] = []

    def new_object(self, name: str, kind: str) -> int:
        oid = len(self.objects) + 1
        self.objects.append(SceneObject(oid, name, kind))
        return oid

    def add(self, tris: np.ndarray, rgb: tuple[int, int, int] | np.ndarray, oid: int) -> None:
        tris = np.asarray(tris, dtype=np.float32).reshape(-1, 3, 3)
        col = np.asarray(rgb, dtype=np.float32).reshape(-1, 3) / 255.0
        self.tris.append(tris)
        self.cols.append(np.broadcast_to(col, (len(tris), 3)) if len(col) == 1 else col)
        self.ids.append(np.full(len(tris), oid, dtype=np.int32))

    def box(self, cx: float, cy: float, yaw: float, length: float, width: float, z0: float, z1: float,
            side_rgb: tuple[int, int, int], top_rgb: tuple[int, int, int], oid: int, dx: float = 0.0) -> None:
        sides, tops = _prism(_rect(cx, cy, yaw, length, width, z0, dx), _rect(cx, cy, yaw, length, width, z1, dx))
        self.add(sides, side_rgb, oid)
        self.add(tops, top_rgb, oid)

    def build(self) -> SceneMesh:
        return SceneMesh(np.concatenate(self.tris), np.concatenate(self.cols).astype(np.float32),
                         np.concatenate(self.ids), tuple(self.objects))


def _ground(b: _Builder, layout: Layout, rng: np.random.Generator) -> None:
    h = layout.size_m / 2
    oid = b.new_object("ground", "ground")
    tile = 10.0
    n = max(1, int(round(layout.size_m / tile)))
    edges = np.linspace(-h, h, n + 1)
    x0, y0 = np.meshgrid(edges[:-1], edges[:-1])
    x1, y1 = np.meshgrid(edges[1:], edges[1:])
    x0, y0, x1, y1 = (a.ravel() for a in (x0, y0, x1, y1))
    z = np.zeros_like(x0)
    a, bb, c, d = (np.stack(p, axis=1) for p in ((x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)))
    tris = np.concatenate([np.stack([a, bb, c], 1), np.stack([a, c, d], 1)])
    base = np.array([86, 128, 60], dtype=np.float32)
    jitter = rng.uniform(0.93, 1.07, size=(len(x0), 1)) * base
    tint = rng.uniform(-4, 4, size=(len(x0), 3))
    col = np.clip(np.concatenate([jitter + tint, jitter + tint]), 0, 255)
    b.add(tris, col, oid)
    s = h + GROUND_SKIRT_M
    skirt = [(-s, -s, s, -h), (-s, h, s, s), (-s, -h, -h, h), (h, -h, s, h)]
    for xa, ya, xb, yb in skirt:
        q = np.array([[xa, ya, 0], [xb, ya, 0], [xb, yb, 0], [xa, yb, 0]], dtype=np.float32)
        b.add(np.stack([q[[0, 1, 2]], q[[0, 2, 3]]]), (78, 116, 56), oid)


def _patches(b: _Builder, layout: Layout) -> None:
    ids: dict[str, int] = {}
    for p in layout.patches:
        if p.kind not in ids:
            ids[p.kind] = b.new_object(p.kind, p.kind)
        q = _rect(p.box.cx, p.box.cy, p.box.yaw, p.box.length, p.box.width, p.z)
        b.add(np.stack([q[[0, 1, 2]], q[[0, 2, 3]]]), _PATCH_RGB[p.kind], ids[p.kind])


def _houses(b: _Builder, layout: Layout) -> None:
    for h in layout.houses:
        oid = b.new_object(h.id, "building")
        bx = h.box
        base = _rect(bx.cx, bx.cy, bx.yaw, bx.length, bx.width, 0.0)
        eave = _rect(bx.cx, bx.cy, bx.yaw, bx.length, bx.width, h.wall_height)
        sides, _ = _prism(base, eave)
        b.add(sides, h.wall_color, oid)
        # windows and a door on both long walls: darker quads just off the wall
        c, s = math.cos(bx.yaw), math.sin(bx.yaw)
        for side in (-1, 1):
            nrm = np.array([-s, c]) * side
            off = (bx.width / 2 + 0.03) * nrm
            n_win = max(1, int(bx.length // 4))
            for k in range(n_win):
                u = -bx.length / 2 + (k + 0.5) * bx.length / n_win
                centre = np.array([bx.cx, bx.cy]) + u * np.array([c, s]) + off
                for z0, z1 in ((1.0, 2.2),) + (((3.8, 5.0),) if h.wall_height > 5 else ()):
                    half = 0.6 * np.array([c, s])
                    p0, p1 = centre - half, centre + half
                    q = np.array([[*p0, z0], [*p1, z0], [*p1, z1], [*p0, z1]])
                    if side > 0:  # keep the winding outward
                        q = q[[1, 0, 3, 2]]
                    b.add(np.stack([q[[0, 1, 2]], q[[0, 2, 3]]]), (52, 62, 74), oid)
        # gable roof with the ridge along the box's length
        r0 = np.array([bx.cx - bx.length / 2 * c, bx.cy - bx.length / 2 * s, h.height])
        r1 = np.array([bx.cx + bx.length / 2 * c, bx.cy + bx.length / 2 * s, h.height])
        e0, e1, e2, e3 = eave  # (-l,-w), (+l,-w), (+l,+w), (-l,+w)
        slopes = np.array([[e0, e1, r1], [e0, r1, r0], [e2, e3, r0], [e2, r0, r1]])
        gables = np.array([[e1, e2, r1], [e3, e0, r0]])
        b.add(slopes, h.roof_color, oid)
        b.add(gables, h.wall_color, oid)


def _barriers(b: _Builder, layout: Layout) -> None:
    for f in layout.barriers:
        oid = b.new_object(f.id, f.kind)
        top = tuple(min(255, int(v * 1.1)) for v in f.color)
        b.box(f.box.cx, f.box.cy, f.box.yaw, f.box.length, f.box.width, 0.0, f.height, f.color, top, oid)  # type: ignore[arg-type]


def _trees(b: _Builder, layout: Layout, rng: np.random.Generator) -> None:
    sphere = trimesh.creation.icosphere(subdivisions=1)
    verts0 = np.asarray(sphere.vertices, dtype=np.float64)
    faces = np.asarray(sphere.faces)
    for t in layout.trees:
        oid = b.new_object(t.id, "tree")
        b.box(t.x, t.y, 0.0, 2 * t.trunk_radius, 2 * t.trunk_radius, 0.0, t.canopy_z, _TRUNK_RGB, _TRUNK_RGB, oid)
        v = verts0 * rng.uniform(0.85, 1.12, size=(len(verts0), 1))
        v = v * np.array([t.canopy_radius, t.canopy_radius, 0.85 * t.canopy_radius]) + [t.x, t.y, t.canopy_z]
        shade = rng.uniform(0.85, 1.12, size=(len(faces), 1)) * np.array(t.color, dtype=np.float32)
        b.add(v[faces], np.clip(shade, 0, 255), oid)


def car_triangles(b: _Builder, car: CarSpec, oid: int) -> None:
    """A sedan (low body, separate bonnet and boot, small cabin) or an SUV (tall, boxy, long cabin)."""
    paint = PAINT_RGB[car.color]
    length, width, height = car.dimensions
    x, y, yaw = car.x, car.y, car.yaw
    dark = tuple(int(v * 0.8) for v in paint)
    if car.type == "suv":
        clear, body_top, cab_len, cab_top_len, cab_dx, cab_w = 0.38, 1.12, 3.35, 3.05, -0.45, width - 0.14
    else:
        clear, body_top, cab_len, cab_top_len, cab_dx, cab_w = 0.30, 0.98, 2.45, 1.55, -0.25, width - 0.22
    b.box(x, y, yaw, length, width, clear, body_top, dark, paint, oid)  # type: ignore[arg-type]
    bottom = _rect(x, y, yaw, cab_len, cab_w, body_top, cab_dx)
    top = _rect(x, y, yaw, cab_top_len, cab_w - 0.16, height, cab_dx - (0.1 if car.type == "suv" else 0.05))
    sides, roof = _prism(bottom, top)
    b.add(sides, _GLASS_RGB, oid)
    b.add(roof, paint, oid)
    for sx in (-1, 1):
        for sy in (-1, 1):
            c, s = math.cos(yaw), math.sin(yaw)
            u, v = sx * (length / 2 - 0.85), sy * (width / 2 - 0.14)
            b.box(x + u * c - v * s, y + u * s + v * c, yaw, 0.68, 0.26, 0.0, clear + 0.32, _TYRE_RGB, _TYRE_RGB, oid)


def build_scene(world: ResolvedWorld, seed: int) -> SceneMesh:
    """All meshes of the world; `seed` drives only cosmetic jitter (grass tiles, canopies)."""
    rng = np.random.default_rng([seed, 0x5CE4E])
    b = _Builder()
    _ground(b, world.layout, rng)
    _patches(b, world.layout)
    _houses(b, world.layout)
    _barriers(b, world.layout)
    _trees(b, world.layout, rng)
    for car in world.cars:
        car_triangles(b, car, b.new_object(car.id, "car"))
    return b.build()
