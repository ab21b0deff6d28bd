"""Backends of `project_to_3d`: robust masked point cloud (default) and bbox centre (baseline)."""

from __future__ import annotations

import numpy as np

from mission.frame import Frame

from ..localisation import project_bbox_center, project_pointcloud
from ..registry import backend
from ..types import Detection, Mask, Point3D

METHODS = ("pointcloud", "bbox_center")


def _box_mask(frame: Frame, d: Detection) -> Mask:
    h, w = frame.depth.shape
    m = np.zeros((h, w), dtype=bool)
    x0, y0, x1, y1 = d.box
    m[max(int(y0), 0):min(int(np.ceil(y1)), h), max(int(x0), 0):min(int(np.ceil(x1)), w)] = True
    return Mask(m)


def _project(frame: Frame, target: Mask | Detection, method: str) -> Point3D:
    if method not in METHODS:
        raise ValueError(f"project_to_3d: unknown method {method!r}; use one of {', '.join(METHODS)}")
    if method == "pointcloud":
        return project_pointcloud(frame, target if isinstance(target, Mask) else _box_mask(frame, target))
    if isinstance(target, Detection):
        return project_bbox_center(frame, target)
    box = target.box
    if box is None:
        raise ValueError("project_to_3d: empty mask")
    return project_bbox_center(frame, Detection(box, 1.0, "mask"))


@backend("project_to_3d", "pointcloud")
def project_pointcloud_backend(frame: Frame, target: Mask | Detection, method: str | None = None) -> Point3D:
    """Robust mean of the masked depth points (a detection's whole box when no mask is given)."""
    return _project(frame, target, method or "pointcloud")


@backend("project_to_3d", "bbox_center")
def project_bbox_center_backend(frame: Frame, target: Mask | Detection, method: str | None = None) -> Point3D:
    """Depth at the box centre, back-projected (the YOLO-World baseline's projection)."""
    return _project(frame, target, method or "bbox_center")
