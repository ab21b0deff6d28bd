"""Per-pixel geometry of a frame: back-projected points and height above the (flat) ground."""

from __future__ import annotations

import numpy as np

from mission.frame import Frame


def pixel_points(frame: Frame, region: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """ENU point (h x w x 3) of every pixel of `region` (x0, y0, x1, y1; default whole frame); NaN for sky."""
    k = frame.intrinsics
    x0, y0, x1, y1 = region or (0, 0, k.width, k.height)
    u, v = np.meshgrid(np.arange(x0, x1) + 0.5, np.arange(y0, y1) + 0.5)
    d = frame.depth[y0:y1, x0:x1].astype(np.float64)
    d = np.where(np.isfinite(d), d, np.nan)
    r = frame.camera.rotation
    cam = np.stack([(u - k.cx) / k.fx * d, (v - k.cy) / k.fy * d, d], axis=-1)
    return frame.camera.position + cam @ r.T


def height_map(frame: Frame, region: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Height above ground (m) of every pixel, assuming flat ground at z = 0; NaN for sky."""
    return pixel_points(frame, region)[..., 2]
