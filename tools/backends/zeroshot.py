"""Untrained ("zero-shot") colour and type classifiers, for the ablations.

Colour: each pixel of the box's centre votes for its nearest prototype in CIELAB among the eight
paint colours and a few background materials (grass, asphalt, concrete, glass, tyres); background
votes are discarded. Type: the height of the object's top from depth (an SUV is taller).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mission.frame import Frame
from mission.vocabulary import PAINT_RGB

from ..geometry import height_map
from ..registry import backend
from ..toolkit import ToolResources
from ..types import Detection, ScoredLabels

_BACKGROUND_RGB = {"grass": (86, 128, 60), "asphalt": (70, 72, 76), "concrete": (168, 166, 160),
                   "glass": (38, 46, 58), "tyre": (24, 24, 24), "gravel": (128, 124, 118)}


def _lab(rgb: np.ndarray) -> np.ndarray:
    """CIELAB of uint8 RGB values (N x 3)."""
    return cv2.cvtColor(rgb.reshape(-1, 1, 3).astype(np.uint8), cv2.COLOR_RGB2LAB).reshape(-1, 3).astype(np.float32)


_NAMES = list(PAINT_RGB) + list(_BACKGROUND_RGB)
_PROTOTYPES = _lab(np.array(list(PAINT_RGB.values()) + list(_BACKGROUND_RGB.values())))


def _central(frame: Frame, detection: Detection, keep: float) -> tuple[int, int, int, int]:
    h, w = frame.depth.shape
    x0, y0, x1, y1 = detection.box
    cx, cy, hw, hh = (x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) * keep / 2, (y1 - y0) * keep / 2
    a, b = max(int(cx - hw), 0), max(int(cy - hh), 0)
    return a, b, max(min(int(math.ceil(cx + hw)), w), a + 1), max(min(int(math.ceil(cy + hh)), h), b + 1)


class ZeroShotOptions(BaseModel):
    """Options of the zero-shot classifiers."""

    model_config = ConfigDict(extra="forbid")

    central_fraction: float = Field(0.6, gt=0, le=1, description="part of the box (each side) that votes")
    suv_height_m: float = Field(1.65, description="tops above this height look like an SUV")
    height_softness_m: float = Field(0.1, gt=0)


@backend("classify_object_attributes", "zeroshot", options=ZeroShotOptions)
class ZeroShotColour:
    """Nearest colour prototype in CIELAB, by pixel votes in the box's centre."""

    def __init__(self, options: ZeroShotOptions | None, resources: ToolResources) -> None:
        self.options = options or ZeroShotOptions()

    def __call__(self, frame: Frame, detection: Detection, attributes: list[str]) -> ScoredLabels:
        if not attributes:
            raise ValueError("classify_object_attributes needs at least one attribute")
        a, b, c, d = _central(frame, detection, self.options.central_fraction)
        lab = _lab(frame.rgb[b:d, a:c].reshape(-1, 3))
        dist = ((lab[:, None, :] - _PROTOTYPES[None, :, :]) ** 2).sum(axis=2)
        votes = np.bincount(dist.argmin(axis=1), minlength=len(_NAMES)).astype(np.float64)
        counts = {name: votes[i] for i, name in enumerate(_NAMES)}
        scores = np.array([counts.get(attr.lower(), 0.0) + 1.0 for attr in attributes])
        return ScoredLabels({attr: float(s) for attr, s in zip(attributes, scores / scores.sum())})


@backend("classify_object_types", "zeroshot", options=ZeroShotOptions)
class ZeroShotType:
    """SUV or sedan from the height of the object's top (depth back-projected, flat ground)."""

    def __init__(self, options: ZeroShotOptions | None, resources: ToolResources) -> None:
        self.options = options or ZeroShotOptions()

    def __call__(self, frame: Frame, detection: Detection, types: list[str]) -> ScoredLabels:
        if not types:
            raise ValueError("classify_object_types needs at least one type")
        z = height_map(frame, _central(frame, detection, 1.0))
        z = z[np.isfinite(z) & (z > 0.2) & (z < 3.0)]
        top = float(np.percentile(z, 95)) if len(z) else self.options.suv_height_m
        p_suv = 1.0 / (1.0 + math.exp(-(top - self.options.suv_height_m) / self.options.height_softness_m))
        known = {"suv": p_suv, "sedan": 1.0 - p_suv}
        raw = np.array([known.get(t.lower(), 0.0) + 1e-3 for t in types])
        return ScoredLabels({t: float(s) for t, s in zip(types, raw / raw.sum())})
