"""Oracle backends from the simulator's segmentation ("ground-truth perception", the paper's Table IV).

They need `Frame.seg` (SimConfig(segmentation=True)) and `ToolResources.objects` (id -> ObjectInfo,
from the simulator). `find` reports only cars within `report_radius_m` of the camera: by default on the
ground (the median ground distance of the car's visible pixels), since at the mission altitude of 30 m a
3D radius of 25 m would hold no car at all; `measure="depth"` takes the median planar depth instead,
which at 30 m and a 50 deg pitch leaves only the image's bottom rows (a 2-3 m deep strip under the UAV).
"""

from __future__ import annotations

import numpy as np
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from mission.camera import backproject
from mission.frame import Frame

from ..registry import backend
from ..toolkit import ObjectInfo, ToolResources
from ..types import Detection, Mask, ScoredLabels

_SURE = 0.999


class OracleOptions(BaseModel):
    """Options of the oracle backends."""

    model_config = ConfigDict(extra="forbid")

    report_radius_m: float = Field(25.0, gt=0, description="cars farther than this from the camera are not found")
    measure: Literal["ground", "depth"] = Field("ground", description="report_radius_m is the ground distance from "
                                                "the camera, or the planar depth (image z; this toolkit's oracle "
                                                "before SNaC: only the image's bottom rows)")
    min_pixels: int = Field(12, ge=1, description="cars with fewer visible pixels are not found")


class _Oracle:
    def __init__(self, options: OracleOptions | None, resources: ToolResources) -> None:
        self.options = options or OracleOptions()
        if not resources.objects:
            raise ValueError("oracle backends need ToolResources.objects (segmentation id -> ObjectInfo); "
                             "build them with neusis.perception.oracle_resources(simulator)")
        self.objects = dict(resources.objects)
        self.car_ids = np.array(sorted(i for i, o in self.objects.items() if o.kind == "car"), dtype=np.int32)

    @staticmethod
    def _seg(frame: Frame) -> np.ndarray:
        if frame.seg is None:
            raise ValueError("oracle backends need Frame.seg: run the simulator with SimConfig(segmentation=True)")
        return frame.seg

    def object_in(self, frame: Frame, detection: Detection) -> tuple[int, ObjectInfo]:
        """The car whose pixels dominate the detection's box."""
        seg = self._seg(frame)
        x0, y0, x1, y1 = (int(round(v)) for v in detection.box)
        ids = seg[max(y0, 0):max(y1, 0), max(x0, 0):max(x1, 0)].ravel()
        ids = ids[np.isin(ids, self.car_ids)]
        if len(ids) == 0:
            raise ValueError("oracle: no car in the detection's box")
        oid = int(np.bincount(ids).argmax())
        return oid, self.objects[oid]


@backend("find", "oracle", options=OracleOptions)
class OracleFind(_Oracle):
    """Every car visible in the segmentation within the report radius, with its exact box, score 1."""

    def __call__(self, frame: Frame, object_name: str) -> list[Detection]:
        if object_name.lower() not in ("car", "cars", "vehicle", "vehicles", "sedan", "suv"):
            return []
        seg = self._seg(frame)
        present = np.intersect1d(np.unique(seg), self.car_ids)
        out = []
        for oid in present:
            v, u = np.nonzero(seg == oid)
            if len(v) < self.options.min_pixels:
                continue
            depth = frame.depth[v, u].astype(np.float64)
            ok = np.isfinite(depth) & (depth > 0)
            if not ok.any():
                continue
            if self.options.measure == "depth":
                far = float(np.median(depth[ok]))
            else:
                rel = backproject(frame.camera, frame.intrinsics, u[ok], v[ok], depth[ok]) - frame.camera.position
                far = float(np.median(np.hypot(rel[:, 0], rel[:, 1])))
            if far > self.options.report_radius_m:
                continue
            out.append(Detection((float(u.min()), float(v.min()), float(u.max() + 1), float(v.max() + 1)), 1.0,
                                 object_name))
        return sorted(out, key=lambda d: -d.width * d.height)


@backend("segment", "oracle", options=OracleOptions)
class OracleSegment(_Oracle):
    """The exact pixels of the car in the detection's box."""

    def __call__(self, frame: Frame, detection: Detection) -> Mask:
        oid, _ = self.object_in(frame, detection)
        return Mask(self._seg(frame) == oid)


def _one_hot(labels: list[str], truth: str | None) -> ScoredLabels:
    if not labels:
        raise ValueError("need at least one label")
    if truth not in labels:
        return ScoredLabels({lab: 1.0 / len(labels) for lab in labels})
    rest = (1.0 - _SURE) / (len(labels) - 1) if len(labels) > 1 else 0.0
    return ScoredLabels({lab: (_SURE if lab == truth else rest) if len(labels) > 1 else 1.0 for lab in labels})


@backend("classify_object_attributes", "oracle", options=OracleOptions)
class OracleAttributes(_Oracle):
    """The true colour of the car in the box (probability 0.999)."""

    def __call__(self, frame: Frame, detection: Detection, attributes: list[str]) -> ScoredLabels:
        _, info = self.object_in(frame, detection)
        return _one_hot(list(attributes), info.car_color)


@backend("classify_object_types", "oracle", options=OracleOptions)
class OracleTypes(_Oracle):
    """The true type of the car in the box (probability 0.999)."""

    def __call__(self, frame: Frame, detection: Detection, types: list[str]) -> ScoredLabels:
        _, info = self.object_in(frame, detection)
        return _one_hot(list(types), info.car_type)
