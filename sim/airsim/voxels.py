"""AirSim's voxel grid (`simCreateVoxelGrid`'s binvox file) as an ENU `OccupancyGrid`.

AirSim writes `dim nx nz ny` and run-length pairs (value, count) over voxel i + nx * (k + nz * j), where
i steps north, j east and k up, by `res` metres, around the NED centre it was given: voxel (i, j, k) is
centred at north = n + (i - nx // 2) * res, east = e + (j - ny // 2) * res, up = -d + (k - nz // 2) * res."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mission.maps import GridSpec, OccupancyGrid


@dataclass(frozen=True)
class VoxelRequest:
    """The `simCreateVoxelGrid` arguments whose voxels are the cells of a grid from (x0, y0, 0) ENU."""

    centre_ned: tuple[float, float, float]
    size_x: int
    size_y: int
    size_z: int
    res: float

    @classmethod
    def covering(cls, x0: float, y0: float, size_m: float, height_m: float, res: float) -> "VoxelRequest":
        """Voxels of `res` over [x0, x0 + size_m) x [y0, y0 + size_m) x [0, height_m) ENU (sizes rounded up)."""
        size, height = int(math.ceil(size_m)), int(math.ceil(height_m))
        n_e, n_n, n_u = int(size / res), int(size / res), int(height / res)  # AirSim's cell counts
        north = y0 + (n_n // 2 + 0.5) * res
        east = x0 + (n_e // 2 + 0.5) * res
        up = (n_u // 2 + 0.5) * res
        return cls((north, east, -up), size, size, height, res)

    def counts(self) -> tuple[int, int, int]:
        """(nx north, ny east, nz up) voxels, as AirSim counts them."""
        return int(self.size_x / self.res), int(self.size_y / self.res), int(self.size_z / self.res)


def read_binvox(path: Path) -> tuple[tuple[int, int, int], np.ndarray]:
    """The `dim` line (nx, nz, ny) and the flat voxel values of a binvox file."""
    raw = path.read_bytes()
    dims: tuple[int, int, int] | None = None
    pos = 0
    while True:
        end = raw.index(b"\n", pos)
        line = raw[pos:end].decode("ascii").strip()
        pos = end + 1
        if line.startswith("dim"):
            a, b, c = (int(v) for v in line.split()[1:4])
            dims = (a, b, c)
        if line == "data":
            break
    if dims is None:
        raise ValueError(f"{path}: a binvox file without a dim line")
    pairs = np.frombuffer(raw[pos:pos + (len(raw) - pos) // 2 * 2], dtype=np.uint8).reshape(-1, 2)
    flat = np.repeat(pairs[:, 0].astype(bool), pairs[:, 1].astype(np.int64))
    if flat.size != dims[0] * dims[1] * dims[2]:
        raise ValueError(f"{path}: {flat.size} voxels for dim {dims}")
    return dims, flat


def occupancy_from_binvox(path: Path, request: VoxelRequest) -> OccupancyGrid:
    """The voxel file AirSim wrote for `request` as an ENU occupancy grid (`occupied[up, north, east]`)."""
    nx, ny, nz = request.counts()
    dims, flat = read_binvox(path)
    if dims != (nx, nz, ny):
        raise ValueError(f"{path}: dim {dims}, expected {(nx, nz, ny)} for the request")
    occupied = flat.reshape(ny, nz, nx).transpose(1, 2, 0)  # [j east, k up, i north] -> [k, i, j]
    n, e, d = request.centre_ned
    r = request.res
    grid = GridSpec(e - (ny // 2) * r - r / 2, n - (nx // 2) * r - r / 2, r, ny, nx)
    return OccupancyGrid(grid, -d - (nz // 2) * r - r / 2, r, np.ascontiguousarray(occupied))
