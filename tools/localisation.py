"""3D localisation: masked depth point clouds (robust centre) and the bbox-centre baseline."""

from __future__ import annotations

import numpy as np

from mission.camera import backproject
from mission.frame import Frame

from .quantiles import median, percentiles
from .types import Detection, Mask, Point3D

#: Relative depth noise assumed for the covariance (the simulator's clear-day sensor is 0.4 %).
DEPTH_NOISE_REL = 0.01
#: Pixel noise (px) of the image position of an object's centre.
PIXEL_NOISE_PX = 1.0
#: Spread (m) between the visible surface's mean and the object's centre.
SURFACE_BIAS_M = 0.6


def _ray_covariance(frame: Frame, centre: np.ndarray, range_m: float, extra_along: float = 0.0) -> np.ndarray:
    """Covariance of a point at `range_m` along its viewing ray: depth noise along it, pixel noise across."""
    k = frame.intrinsics
    ray = centre - frame.camera.position
    ray = ray / max(float(np.linalg.norm(ray)), 1e-9)
    sd_along = DEPTH_NOISE_REL * range_m + SURFACE_BIAS_M + extra_along
    sd_across = PIXEL_NOISE_PX * range_m / k.fx + SURFACE_BIAS_M
    return (sd_across ** 2) * np.eye(3) + (sd_along ** 2 - sd_across ** 2) * np.outer(ray, ray)


#: How many masked depth points a Point3D carries for the world model (evenly thinned).
SAMPLES = 256


def robust_centre(pts: np.ndarray) -> np.ndarray:
    """Centre of an object's visible surface points: the middle of their 5-95 % ground extent, at their mean height."""
    centre = pts.mean(axis=0)
    if len(pts) >= 8:  # the visible surface's mean leans towards the camera: use the extent's middle
        for axis in (0, 1):
            lo, hi = percentiles(np.ascontiguousarray(pts[:, axis]), (5, 95))
            centre[axis] = (lo + hi) / 2
    return centre


def project_pointcloud(frame: Frame, mask: Mask, max_points: int = 4000) -> Point3D:
    """Robust centre of the masked depth points after rejecting outliers (background leaking in).

    Pixels without a depth return are dropped; the nearest dense depth cluster is kept (pixels
    more than max(1.5 m, 3 robust sigmas) from the median of the nearer half are background). The
    centre is the middle of the inliers' 5-95 % extent on the ground plane (the plain mean leans
    towards the camera, which sees only the near side) at their mean height; the covariance is the
    spread of the inliers' mean plus a ray-aligned sensor model that grows with range. Raises
    ValueError when no masked pixel has a depth.
    """
    if mask.pixels.shape != frame.depth.shape:
        raise ValueError(f"mask {mask.pixels.shape} does not match the frame {frame.depth.shape}")
    v, u = mask.nonzero()
    d = frame.depth[v, u]
    ok = np.isfinite(d) & (d > 0)
    v, u, d = v[ok], u[ok], d[ok].astype(np.float64)
    if len(d) == 0:
        raise ValueError("project_to_3d: no masked pixel has a depth return")
    if len(d) > max_points:  # deterministic thinning keeps cost bounded on big masks
        keep = np.linspace(0, len(d) - 1, max_points).astype(np.int64)
        v, u, d = v[keep], u[keep], d[keep]
    near = median(d[d <= median(d)])
    mad = median(np.abs(d - near)) * 1.4826
    inlier = np.abs(d - near) <= max(1.5, 3.0 * mad)
    pts = backproject(frame.camera, frame.intrinsics, u[inlier], v[inlier], d[inlier])
    centre = robust_centre(pts)
    pick = np.linspace(0, len(d) - 1, min(SAMPLES, len(d))).astype(np.int64)
    samples = backproject(frame.camera, frame.intrinsics, u[pick], v[pick], d[pick]).astype(np.float32)
    spread = np.cov(pts.T) / len(pts) if len(pts) > 3 else np.zeros((3, 3))
    range_m = median(d[inlier])
    cov = _ray_covariance(frame, centre, range_m) + spread
    return Point3D(centre, cov, n_points=int(len(pts)), method="pointcloud",
                   extras={"rejected": float((~inlier).sum()), "range_m": range_m},
                   samples=samples)


def project_bbox_center(frame: Frame, detection: Detection) -> Point3D:
    """Back-project the pixel at the box centre at its depth (the YOLO-World baseline's projection).

    When the centre pixel has no depth return, the nearest pixel with one inside the box is used.
    """
    h, w = frame.depth.shape
    cx, cy = detection.centre
    u, v = min(max(int(cx), 0), w - 1), min(max(int(cy), 0), h - 1)
    d = float(frame.depth[v, u])
    if not np.isfinite(d):
        x0, y0, x1, y1 = (int(np.floor(detection.box[0])), int(np.floor(detection.box[1])),
                          int(np.ceil(detection.box[2])), int(np.ceil(detection.box[3])))
        sub = frame.depth[max(y0, 0):min(y1, h), max(x0, 0):min(x1, w)]
        vv, uu = np.nonzero(np.isfinite(sub))
        if len(vv) == 0:
            raise ValueError("project_to_3d: no pixel in the box has a depth return")
        i = int(np.argmin((vv + max(y0, 0) - v) ** 2 + (uu + max(x0, 0) - u) ** 2))
        v, u = int(vv[i] + max(y0, 0)), int(uu[i] + max(x0, 0))
        d = float(frame.depth[v, u])
    p = backproject(frame.camera, frame.intrinsics, np.array([u]), np.array([v]), np.array([d]))[0]
    cov = _ray_covariance(frame, p, d, extra_along=1.0)
    return Point3D(p, cov, n_points=1, method="bbox_center")
