"""Per-pixel geometry of a frame: back-projected points and height above the (flat) ground."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from mission.camera import Region, backproject, backproject_rays, pixel_grid, pixel_rays
from mission.frame import CameraIntrinsics, Frame


@lru_cache(maxsize=4)
def _frame_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """The rays of every pixel of an image (read-only): the same for every frame of a camera."""
    out = pixel_rays(intrinsics)
    out.setflags(write=False)
    return out


def pixel_points(frame: Frame, region: Region | None = None) -> np.ndarray:
    """ENU point (h x w x 3) of every pixel of `region` (x0, y0, x1, y1; default whole frame); NaN for sky."""
    if region is None:
        d = frame.depth.astype(np.float64)
        return backproject_rays(frame.camera, _frame_rays(frame.intrinsics), np.where(np.isfinite(d), d, np.nan))
    u, v = pixel_grid(frame.intrinsics, region)
    d = frame.depth[v, u].astype(np.float64)
    d = np.where(np.isfinite(d), d, np.nan)
    return backproject(frame.camera, frame.intrinsics, u, v, d)


def height_map(frame: Frame, region: Region | None = None) -> np.ndarray:
    """Height above ground (m) of every pixel, assuming flat ground at z = 0; NaN for sky."""
    return pixel_points(frame, region)[..., 2]


def depth_edges(depth: np.ndarray, relative: float) -> np.ndarray:
    """Pixels (H x W bool) whose depth jumps by more than `relative` of the nearer one to a neighbour:
    the borders between objects at different distances (sky counts as very far)."""
    d = np.where(np.isfinite(depth), depth.astype(np.float64), 1e6)
    edge = np.zeros(d.shape, dtype=bool)
    edge[:, 1:] |= np.abs(np.diff(d, axis=1)) > relative * np.minimum(d[:, 1:], d[:, :-1])
    edge[1:, :] |= np.abs(np.diff(d, axis=0)) > relative * np.minimum(d[1:, :], d[:-1, :])
    return edge
