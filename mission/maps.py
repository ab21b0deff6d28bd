"""Prior knowledge handed to the world model: a bird's-eye-view class map and a voxel occupancy grid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: BEV classes, in the order of their integer codes.
BEV_CLASSES: tuple[str, ...] = ("grass", "road", "sidewalk", "driveway", "building", "tree", "hedge", "fence")


@dataclass(frozen=True)
class GridSpec:
    """A regular 2D grid: cell (iy, ix) covers [x0 + ix*res, x0 + (ix+1)*res) x [y0 + iy*res, ...)."""

    x0: float
    y0: float
    resolution: float
    nx: int
    ny: int

    def cell_of(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Integer cell indices (iy, ix) of ENU points; may fall outside the grid."""
        ix = np.floor((np.asarray(x) - self.x0) / self.resolution).astype(np.int64)
        iy = np.floor((np.asarray(y) - self.y0) / self.resolution).astype(np.int64)
        return iy, ix

    def inside(self, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        return (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max), for plotting with origin='lower'."""
        return (self.x0, self.x0 + self.nx * self.resolution, self.y0, self.y0 + self.ny * self.resolution)


@dataclass(frozen=True)
class BEVMap:
    """Top-down class map; `classes[iy, ix]` indexes BEV_CLASSES (row 0 is the southern edge)."""

    grid: GridSpec
    classes: np.ndarray

    def class_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Class codes at ENU points; points off the map read as grass (0)."""
        iy, ix = self.grid.cell_of(x, y)
        ok = self.grid.inside(iy, ix)
        out = np.zeros(np.shape(iy), dtype=np.uint8)
        out[ok] = self.classes[iy[ok], ix[ok]]
        return out


@dataclass(frozen=True)
class OccupancyGrid:
    """Static voxels (buildings, trees, fences, hedges; not cars): `occupied[iz, iy, ix]`."""

    grid: GridSpec
    z0: float
    dz: float
    occupied: np.ndarray

    def is_occupied(self, points: np.ndarray) -> np.ndarray:
        """Whether each ENU point (N x 3) lies in an occupied voxel (outside the grid: free)."""
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        iy, ix = self.grid.cell_of(p[:, 0], p[:, 1])
        iz = np.floor((p[:, 2] - self.z0) / self.dz).astype(np.int64)
        ok = self.grid.inside(iy, ix) & (iz >= 0) & (iz < self.occupied.shape[0])
        out = np.zeros(len(p), dtype=bool)
        out[ok] = self.occupied[iz[ok], iy[ok], ix[ok]]
        return out

    def height_map(self) -> np.ndarray:
        """Top of the highest occupied voxel per cell (m; 0 where the column is empty)."""
        nz = self.occupied.shape[0]
        top = nz - np.argmax(self.occupied[::-1], axis=0)
        top[~self.occupied.any(axis=0)] = 0
        return self.z0 + top * self.dz


@dataclass(frozen=True)
class PriorMaps:
    """What the world model is initialised with, as in the paper."""

    bev: BEVMap
    occupancy: OccupancyGrid
