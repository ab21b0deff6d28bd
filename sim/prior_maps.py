"""The world model's prior knowledge exported from a layout: BEV class map and voxel occupancy."""

from __future__ import annotations

import cv2
import numpy as np

from mission.geometry import OrientedBox
from mission.layout import Layout
from mission.maps import BEV_CLASSES, BEVMap, GridSpec, OccupancyGrid, PriorMaps

_CODE = {name: i for i, name in enumerate(BEV_CLASSES)}


def _cells(grid: GridSpec, corners: np.ndarray) -> np.ndarray:
    """Polygon corners (N x 2, ENU) as fillPoly pixel coordinates (x right = +x, y down = +y rows)."""
    # fillPoly's pixel i is centred at i, cell i is centred at x0 + (i + 0.5) * res: shift by half a cell
    px = (corners[:, 0] - grid.x0) / grid.resolution - 0.5
    py = (corners[:, 1] - grid.y0) / grid.resolution - 0.5
    return np.round(np.column_stack([px, py]) * 16).astype(np.int32)  # 4 fractional bits


def _fill_box(img: np.ndarray, grid: GridSpec, box: OrientedBox, value: int) -> None:
    cv2.fillPoly(img, [_cells(grid, box.corners())], value, lineType=cv2.LINE_8, shift=4)


def bev_map(layout: Layout, resolution_m: float = 0.5) -> BEVMap:
    """Top-down classes: grass, road, sidewalk, driveway, building, tree canopy, hedge, fence."""
    n = int(np.ceil(layout.size_m / resolution_m))
    grid = GridSpec(-layout.size_m / 2, -layout.size_m / 2, resolution_m, n, n)
    img = np.zeros((n, n), dtype=np.uint8)
    for kind in ("road", "sidewalk", "driveway"):
        for p in layout.patches:
            if p.kind == kind:
                _fill_box(img, grid, p.box, _CODE[kind])
    for h in layout.houses:
        _fill_box(img, grid, h.box, _CODE["building"])
    for b in layout.barriers:
        _fill_box(img, grid, b.box, _CODE[b.kind])
    for t in layout.trees:
        cx, cy = (t.x - grid.x0) / resolution_m - 0.5, (t.y - grid.y0) / resolution_m - 0.5
        cv2.circle(img, (int(round(cx * 16)), int(round(cy * 16))), int(round(t.canopy_radius / resolution_m * 16)),
                   _CODE["tree"], -1, lineType=cv2.LINE_8, shift=4)
    return BEVMap(grid=grid, classes=img)


def occupancy_grid(layout: Layout, resolution_m: float = 1.0, height_m: float = 40.0) -> OccupancyGrid:
    """Voxels of houses (walls and roof), fences, hedges and trees (trunk and canopy); cars excluded."""
    n = int(np.ceil(layout.size_m / resolution_m))
    nz = int(np.ceil(height_m / resolution_m))
    grid = GridSpec(-layout.size_m / 2, -layout.size_m / 2, resolution_m, n, n)
    occ = np.zeros((nz, n, n), dtype=bool)

    def fill(z0: float, z1: float, footprint: np.ndarray | tuple[float, float, float]) -> None:
        """Mark voxels between heights z0 and z1 over a polygon (N x 2 corners) or a disc (x, y, r)."""
        if isinstance(footprint, tuple):
            x, y, r = footprint
            lo, hi = np.array([x - r, y - r]), np.array([x + r, y + r])
        else:
            lo, hi = footprint.min(axis=0), footprint.max(axis=0)
        (iy0, ix0), (iy1, ix1) = grid.cell_of(lo[0], lo[1]), grid.cell_of(hi[0], hi[1])
        ix0, iy0 = max(int(ix0) - 1, 0), max(int(iy0) - 1, 0)
        ix1, iy1 = min(int(ix1) + 2, n), min(int(iy1) + 2, n)
        if ix1 <= ix0 or iy1 <= iy0:
            return
        local = GridSpec(grid.x0 + ix0 * resolution_m, grid.y0 + iy0 * resolution_m, resolution_m,
                         ix1 - ix0, iy1 - iy0)
        layer = np.zeros((iy1 - iy0, ix1 - ix0), dtype=np.uint8)  # drawn in a window around the object
        if isinstance(footprint, tuple):
            cx, cy = (x - local.x0) / resolution_m - 0.5, (y - local.y0) / resolution_m - 0.5
            cv2.circle(layer, (int(round(cx * 16)), int(round(cy * 16))), int(round(r / resolution_m * 16)), 1, -1,
                       shift=4)
        else:
            cv2.fillPoly(layer, [_cells(local, footprint)], 1, lineType=cv2.LINE_8, shift=4)
        k0, k1 = max(0, int(np.floor(z0 / resolution_m))), min(nz, int(np.ceil(z1 / resolution_m)))
        occ[k0:k1, iy0:iy1, ix0:ix1] |= layer.astype(bool)

    for h in layout.houses:
        fill(0.0, h.wall_height, h.box.corners())
        steps = max(1, int(np.ceil(h.roof_height / resolution_m)))
        for k in range(steps):  # the gable narrows towards the ridge
            z = h.wall_height + k * resolution_m
            frac = 1.0 - (k + 0.5) * resolution_m / max(h.roof_height, 1e-6)
            if frac <= 0:
                break
            b = OrientedBox(h.box.cx, h.box.cy, h.box.yaw, h.box.length, max(h.box.width * frac, resolution_m))
            fill(z, z + resolution_m, b.corners())
    for f in layout.barriers:
        fill(0.0, f.height, f.box.corners())
    for t in layout.trees:
        fill(0.0, t.canopy_z, (t.x, t.y, resolution_m * 0.5))
        for k in range(int(np.floor((t.canopy_z - t.canopy_radius * 0.85) / resolution_m)),
                       int(np.ceil(t.top / resolution_m))):
            dz = (k + 0.5) * resolution_m - t.canopy_z
            r2 = t.canopy_radius ** 2 - (dz / 0.85) ** 2
            if r2 > 0:
                fill(k * resolution_m, (k + 1) * resolution_m, (t.x, t.y, float(np.sqrt(r2))))
    return OccupancyGrid(grid=grid, z0=0.0, dz=resolution_m, occupied=occ)


def prior_maps(layout: Layout) -> PriorMaps:
    """Both maps, at the default resolutions (BEV 0.5 m, voxels 1 m)."""
    return PriorMaps(bev=bev_map(layout), occupancy=occupancy_grid(layout))
