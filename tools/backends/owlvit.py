"""Open-vocabulary `find` with OWL-ViT or OWLv2 (transformers), from a local checkpoint directory."""

from __future__ import annotations

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mission.frame import Frame

from ..foundation.checkpoint import TRANSFORMERS_FILES, resolve_checkpoint
from ..registry import backend
from ..toolkit import ToolResources
from ..types import Detection


class OwlViTOptions(BaseModel):
    """Checkpoint, prompt and the detection thresholds."""

    model_config = ConfigDict(extra="forbid")

    checkpoint: str | None = Field(None, description="checkpoint directory (absolute, or under ToolResources.checkpoint_dir)")
    template: str = Field("a photo of a {}", description="text query with one '{}' for the object name")
    threshold: float = Field(0.1, ge=0, le=1, description="minimum box score")
    nms_iou: float = Field(0.5, gt=0, le=1, description="boxes overlapping a better one more than this are dropped")
    max_detections: int = Field(50, ge=1)


@backend("find", "owlvit", options=OwlViTOptions)
class OwlViTFind:
    """Boxes whose OWL-ViT/OWLv2 score for 'a photo of a <object_name>' passes the threshold, best first."""

    def __init__(self, options: OwlViTOptions | None, resources: ToolResources) -> None:
        import torch
        from transformers import AutoConfig, AutoModelForZeroShotObjectDetection, AutoProcessor

        self.options = o = options or OwlViTOptions()
        if o.template.count("{}") != 1:
            raise ValueError(f"find/owlvit: template needs exactly one '{{}}', got {o.template!r}")
        path = resolve_checkpoint("find/owlvit", o.checkpoint, resources, "owlvit", TRANSFORMERS_FILES,
                                  "an OWL-ViT or OWLv2 checkpoint such as google/owlvit-base-patch32")
        model_type = AutoConfig.from_pretrained(path).model_type
        if model_type not in ("owlvit", "owlv2"):
            raise ValueError(f"find/owlvit: {path} holds a '{model_type}' model, not OWL-ViT/OWLv2")
        self._torch = torch
        self.square = model_type == "owlv2"  # OWLv2 pads the image to a square before resizing
        self.processor = AutoProcessor.from_pretrained(path)
        self.model = AutoModelForZeroShotObjectDetection.from_pretrained(path).eval().to(resources.device)
        self.device = resources.device

    def __call__(self, frame: Frame, object_name: str) -> list[Detection]:
        o = self.options
        h, w = frame.rgb.shape[:2]
        inputs = self.processor(text=[[o.template.format(object_name)]], images=frame.rgb, return_tensors="pt")
        with self._torch.inference_mode():
            outputs = self.model(**{k: v.to(self.device) for k, v in inputs.items()})
        size = (max(h, w), max(h, w)) if self.square else (h, w)
        result = self.processor.post_process_grounded_object_detection(outputs, threshold=o.threshold,
                                                                        target_sizes=[size])[0]
        boxes = result["boxes"].float().cpu().numpy().reshape(-1, 4)
        scores = result["scores"].float().cpu().numpy().reshape(-1)
        boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, w)
        boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, h)
        ok = (boxes[:, 2] - boxes[:, 0] >= 1) & (boxes[:, 3] - boxes[:, 1] >= 1) & np.isfinite(scores)
        boxes, scores = boxes[ok], scores[ok]
        if not len(boxes):
            return []
        xywh = np.column_stack([boxes[:, :2], boxes[:, 2:] - boxes[:, :2]]).tolist()
        keep = np.asarray(cv2.dnn.NMSBoxes(xywh, scores.tolist(), o.threshold, o.nms_iou), dtype=int).reshape(-1)
        keep = sorted(keep.tolist(), key=lambda i: -scores[i])[: o.max_detections]
        return [Detection(tuple(float(v) for v in boxes[i]), float(np.clip(scores[i], 0, 1)), object_name) for i in keep]
