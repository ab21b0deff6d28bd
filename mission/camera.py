"""Pinhole camera maths: rays through pixels, back-projection at planar depth, projection to pixels.

Conventions (design guide): ENU world metres; camera axes x right, y down, z forward, and
`CameraPose.rotation` maps camera to world; depth is planar (along the camera's z axis); pixel (u, v)
(column, row) covers [u, u + 1) x [v, v + 1) in image coordinates, so its centre is (u + 0.5, v + 0.5).
"""

from __future__ import annotations

import numpy as np

from .frame import CameraIntrinsics, CameraPose

#: A pixel region (x0, y0, x1, y1): columns x0..x1 - 1 and rows y0..y1 - 1.
Region = tuple[int, int, int, int]


def pixel_grid(intrinsics: CameraIntrinsics, region: Region | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Column and row indices (h x w int arrays) of every pixel of `region` (default: the whole image)."""
    x0, y0, x1, y1 = region or (0, 0, intrinsics.width, intrinsics.height)
    u, v = np.meshgrid(np.arange(x0, x1), np.arange(y0, y1))
    return u, v


def rays(intrinsics: CameraIntrinsics, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Camera-frame rays (shape of u + (3,)) through the centres of pixels (u, v), with z = 1:
    a ray times a planar depth is the camera-frame point."""
    u, v, k = np.asarray(u), np.asarray(v), intrinsics
    return np.stack([(u + 0.5 - k.cx) / k.fx, (v + 0.5 - k.cy) / k.fy, np.ones(u.shape)], axis=-1)


def pixel_rays(intrinsics: CameraIntrinsics, region: Region | None = None) -> np.ndarray:
    """The rays (h x w x 3, float64, z = 1) of every pixel of `region` (default: the whole image)."""
    return rays(intrinsics, *pixel_grid(intrinsics, region))


def backproject(camera: CameraPose, intrinsics: CameraIntrinsics, u: np.ndarray, v: np.ndarray,
                depth: np.ndarray) -> np.ndarray:
    """ENU points (shape of u + (3,)) of the centres of pixels (u, v) at planar depths `depth` (m; NaN stays NaN)."""
    return backproject_rays(camera, rays(intrinsics, u, v), depth)


def backproject_rays(camera: CameraPose, camera_rays: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """ENU points (shape of depth + (3,)) along camera-frame rays (z = 1, as `rays` gives) at planar depths."""
    d = np.asarray(depth, dtype=np.float64)
    scaled = np.empty(np.broadcast_shapes(camera_rays.shape, d.shape + (1,)), dtype=np.float64)
    for k in range(3):  # one coordinate at a time: numpy's loops over a last axis of 3 are slow
        np.multiply(camera_rays[..., k], d, out=scaled[..., k])
    points = scaled @ camera.rotation.T
    for k in range(3):
        points[..., k] += camera.position[k]
    return points


def project(camera: CameraPose, intrinsics: CameraIntrinsics, points: np.ndarray,
            min_depth: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Image coordinates (N x 2) of ENU points (N x 3), and which lie in front (planar depth > `min_depth`);
    points not in front get NaN. The pixel holding image point (x, y) is (floor(x), floor(y))."""
    cam = camera.world_to_camera(points)
    k, z = intrinsics, cam[..., 2]
    in_front = z > min_depth
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([k.fx * cam[..., 0] / z + k.cx, k.fy * cam[..., 1] / z + k.cy], axis=-1)
    uv[~in_front] = np.nan
    return uv, in_front
