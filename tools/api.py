"""The tool API that GRiD's programs call. Each function is the contract; backends implement it.

The docstrings below are what the reasoner's prompt shows, word for word: keep them short,
precise and about behaviour. `Toolkit` binds one backend per tool from a `ToolConfig`.
"""

from __future__ import annotations

import numpy as np

from mission.frame import Frame

from .registry import tool
from .types import Detection, Mask, Point3D, ScoredLabels, Track


@tool(default="neural")
def find(frame: Frame, object_name: str) -> list[Detection]:
    """Find every instance of `object_name` (e.g. "car") in the frame, most confident first.
    Each Detection has a pixel box (x0, y0, x1, y1), a score in [0, 1] and the label asked for."""


@tool(default="neural")
def segment(frame: Frame, detection: Detection) -> Mask:
    """The pixel mask of the object in `detection` (a bool array of the frame's size)."""


@tool(default="neural")
def classify_object_attributes(frame: Frame, detection: Detection, attributes: list[str]) -> ScoredLabels:
    """Probability of each attribute (colours such as "red", "white") for the object in `detection`;
    the probabilities over `attributes` sum to 1."""


@tool(default="neural")
def classify_object_types(frame: Frame, detection: Detection, types: list[str]) -> ScoredLabels:
    """Probability of each object type (e.g. "sedan", "suv") for the object in `detection`;
    the probabilities over `types` sum to 1."""


@tool(default="ocsort")
def track(frame: Frame, detections: list[Detection]) -> list[Track]:
    """Associate this frame's detections with the objects seen in earlier frames. Returns a Track for
    each confirmed object matched in this frame: a stable `id` across frames, its box, age and the
    matched `detection` (a new object is confirmed after a few consecutive frames)."""


@tool(default="pointcloud")
def project_to_3d(frame: Frame, target: Mask | Detection, method: str | None = None) -> Point3D:
    """3D position (ENU metres, with a 3x3 covariance) of an object given its mask or detection.
    method: "pointcloud" (robust centre of the masked depth points) or "bbox_center" (depth at the
    box centre); None uses the configured method."""


@tool
def crop(frame: Frame, detection: Detection, margin: float = 0.15) -> np.ndarray:
    """The RGB pixels (H x W x 3 uint8) of the detection's box, enlarged by `margin` on each side."""
    h, w = frame.rgb.shape[:2]
    x0, y0, x1, y1 = detection.box
    mx, my = (x1 - x0) * margin, (y1 - y0) * margin
    a, b = max(int(np.floor(x0 - mx)), 0), max(int(np.floor(y0 - my)), 0)
    c, d = min(int(np.ceil(x1 + mx)), w), min(int(np.ceil(y1 + my)), h)
    return frame.rgb[b:max(d, b + 1), a:max(c, a + 1)].copy()
