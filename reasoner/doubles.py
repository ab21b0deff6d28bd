"""Contract doubles of the perception tools, for trial runs of a new program before a mission.

They return well-typed, plausible values (two detections, box masks, uniform labels, one track per
detection, points on the ground), so that every branch of a typical program body runs and name,
type and return-value mistakes surface before the program ever sees a real frame.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from mission.frame import CameraIntrinsics, CameraPose, Frame, Pose
from tools.types import Detection, Mask, Point3D, ScoredLabels, Track


def trial_frame(width: int = 64, height: int = 48) -> Frame:
    """A small synthetic frame: grey ground 20 m below a camera looking straight down."""
    rgb = np.full((height, width, 3), 110, dtype=np.uint8)
    depth = np.full((height, width), 20.0, dtype=np.float32)
    return Frame(index=0, t=0.0, rgb=rgb, depth=depth, pose=Pose(0.0, 0.0, 20.0, 0.0), camera=CameraPose.from_angles(0, 0, 20, 0, -1.5707),
                 intrinsics=CameraIntrinsics.from_fov(width, height), seg=None)


def _labels(labels: Any, what: str) -> ScoredLabels:
    if not isinstance(labels, (list, tuple)) or not labels or not all(isinstance(v, str) for v in labels):
        raise ValueError(f"{what} needs a non-empty list of label strings, got {labels!r}")
    return ScoredLabels({v: 1.0 / len(labels) for v in labels})


def _check_frame(frame: Any, tool: str) -> None:
    if not isinstance(frame, Frame):
        raise TypeError(f"{tool}: the first argument must be the frame, got {type(frame).__name__}")


def _check_detection(d: Any, tool: str) -> None:
    if not isinstance(d, Detection):
        raise TypeError(f"{tool}: expected a Detection, got {type(d).__name__}")


def contract_doubles() -> dict[str, Callable[..., Any]]:
    """Stand-ins for find, segment, classify_object_attributes, classify_object_types, track, project_to_3d."""

    def find(frame: Frame, object_name: str) -> list[Detection]:
        _check_frame(frame, "find")
        if not isinstance(object_name, str):
            raise TypeError(f"find: object_name must be a string, got {type(object_name).__name__}")
        return [Detection((8.0, 10.0, 24.0, 20.0), 0.9, object_name), Detection((36.0, 24.0, 52.0, 34.0), 0.6, object_name)]

    def segment(frame: Frame, detection: Detection) -> Mask:
        _check_frame(frame, "segment")
        _check_detection(detection, "segment")
        m = np.zeros(frame.depth.shape, dtype=bool)
        x0, y0, x1, y1 = (int(v) for v in detection.box)
        m[y0:y1, x0:x1] = True
        return Mask(m)

    def classify_object_attributes(frame: Frame, detection: Detection, attributes: list[str]) -> ScoredLabels:
        _check_frame(frame, "classify_object_attributes")
        _check_detection(detection, "classify_object_attributes")
        return _labels(attributes, "classify_object_attributes")

    def classify_object_types(frame: Frame, detection: Detection, types: list[str]) -> ScoredLabels:
        _check_frame(frame, "classify_object_types")
        _check_detection(detection, "classify_object_types")
        return _labels(types, "classify_object_types")

    def track(frame: Frame, detections: list[Detection]) -> list[Track]:
        _check_frame(frame, "track")
        if not isinstance(detections, (list, tuple)):
            raise TypeError(f"track: detections must be a list, got {type(detections).__name__}")
        for d in detections:
            _check_detection(d, "track")
        return [Track(i + 1, d.box, 3, 3, 0, d) for i, d in enumerate(detections)]

    def project_to_3d(frame: Frame, target: Mask | Detection, method: str | None = None) -> Point3D:
        _check_frame(frame, "project_to_3d")
        if not isinstance(target, (Mask, Detection)):
            raise TypeError(f"project_to_3d: target must be a Mask or Detection, got {type(target).__name__}")
        if method not in (None, "pointcloud", "bbox_center"):
            raise ValueError(f"project_to_3d: unknown method {method!r}")
        return Point3D(np.zeros(3), np.eye(3), 10, method or "pointcloud")

    return {f.__name__: f for f in (find, segment, classify_object_attributes, classify_object_types, track,
                                   project_to_3d)}
