"""Classical (untrained) car detector and segmenter with OpenCV, for the ablations.

Flat-world geometry: pixels are back-projected with their depth; car candidates are connected
regions standing 0.3-2.4 m above the ground, cut at depth discontinuities, whose metric size
fits a car. No learning, no colour: it confuses boxes of the right size (bins, low hedges).
"""

from __future__ import annotations

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mission.frame import Frame

from ..geometry import depth_edges, pixel_points
from ..registry import backend
from ..toolkit import ToolResources
from ..types import Detection, Mask

CAR_WORDS = ("car", "cars", "vehicle", "vehicles", "sedan", "suv", "automobile")


class ClassicalOptions(BaseModel):
    """Thresholds of the classical detector."""

    model_config = ConfigDict(extra="forbid")

    min_height_m: float = Field(0.3, description="lowest point height counted as 'standing on the ground'")
    max_top_m: float = Field(2.4, description="regions reaching higher are not cars (walls, trees)")
    length_m: tuple[float, float] = (3.0, 6.5)
    width_m: tuple[float, float] = (1.2, 3.0)
    depth_edge_rel: float = Field(0.04, description="relative depth jump that separates two objects")
    min_pixels: int = 12


def _components(frame: Frame, o: ClassicalOptions) -> tuple[np.ndarray, list[tuple[int, float]]]:
    """Label image of car-like regions and (label, score) of each."""
    pts = pixel_points(frame)
    z = pts[..., 2]
    finite = np.isfinite(frame.depth)
    jump = depth_edges(frame.depth, o.depth_edge_rel)
    elevated = finite & (np.nan_to_num(z, nan=-1.0) > o.min_height_m) & ~jump
    n, labels, stats, _ = cv2.connectedComponentsWithStats(elevated.astype(np.uint8), connectivity=4)
    found: list[tuple[int, float]] = []
    for lab in range(1, n):
        if stats[lab, cv2.CC_STAT_AREA] < o.min_pixels:
            continue
        sel = labels == lab
        p = pts[sel]
        if np.nanpercentile(p[:, 2], 95) > o.max_top_m:
            continue
        xy = p[:, :2] - p[:, :2].mean(axis=0)
        evals, evecs = np.linalg.eigh(np.cov(xy.T) + 1e-9 * np.eye(2))
        proj = xy @ evecs
        extent = np.percentile(proj, 97, axis=0) - np.percentile(proj, 3, axis=0)
        width, length = float(extent[0]), float(extent[1])
        # a partly visible car shows less than its full length: accept down to 60 % of the minimum
        if not (0.6 * o.length_m[0] <= length <= o.length_m[1] and 0.5 * o.width_m[0] <= width <= o.width_m[1]):
            continue
        fit = min(1.0, length / o.length_m[0]) * min(1.0, width / o.width_m[0])
        found.append((lab, float(np.clip(0.3 + 0.6 * fit, 0.0, 0.95))))
    return labels, found


@backend("find", "classical", options=ClassicalOptions)
class ClassicalFind:
    """Car-sized regions standing on the ground (depth geometry and OpenCV components, no learning)."""

    def __init__(self, options: ClassicalOptions | None, resources: ToolResources) -> None:
        self.options = options or ClassicalOptions()

    def __call__(self, frame: Frame, object_name: str) -> list[Detection]:
        if object_name.lower() not in CAR_WORDS:
            return []
        labels, found = _components(frame, self.options)
        out = []
        for lab, score in found:
            v, u = np.nonzero(labels == lab)
            out.append(Detection((float(u.min()), float(v.min()), float(u.max() + 1), float(v.max() + 1)), score,
                                 object_name))
        return sorted(out, key=lambda d: -d.score)


@backend("segment", "classical", options=ClassicalOptions)
class ClassicalSegment:
    """The largest elevated region inside the box (the box itself when there is none)."""

    def __init__(self, options: ClassicalOptions | None, resources: ToolResources) -> None:
        self.options = options or ClassicalOptions()

    def __call__(self, frame: Frame, detection: Detection) -> Mask:
        h, w = frame.depth.shape
        x0, y0, x1, y1 = detection.box
        a, b = max(int(np.floor(x0)), 0), max(int(np.floor(y0)), 0)
        c, e = min(int(np.ceil(x1)), w), min(int(np.ceil(y1)), h)
        out = np.zeros((h, w), dtype=bool)
        z = pixel_points(frame, (a, b, c, e))[..., 2]
        elevated = (np.nan_to_num(z, nan=-1.0) > self.options.min_height_m).astype(np.uint8)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(elevated, connectivity=4)
        if n > 1:
            best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
            out[b:e, a:c] = labels == best
        else:
            out[b:e, a:c] = True
        return Mask(out)
