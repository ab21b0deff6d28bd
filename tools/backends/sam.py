"""`segment` with SAM (transformers SamModel) prompted by the detection's box, from a local checkpoint."""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mission.frame import Frame

from ..foundation.checkpoint import TRANSFORMERS_FILES, resolve_checkpoint
from ..registry import backend
from ..toolkit import ToolResources
from ..types import Detection, Mask


class SamOptions(BaseModel):
    """Checkpoint and mask threshold."""

    model_config = ConfigDict(extra="forbid")

    checkpoint: str | None = Field(None, description="checkpoint directory (absolute, or under ToolResources.checkpoint_dir)")
    mask_threshold: float = Field(0.0, description="mask logit above which a pixel is in the mask")
    clip_to_box: bool = Field(True, description="drop mask pixels outside the (slightly grown) prompt box")


@backend("segment", "sam", options=SamOptions)
class SamSegment:
    """SAM's best mask (by predicted IoU) for the detection's box; the image is encoded once per frame."""

    def __init__(self, options: SamOptions | None, resources: ToolResources) -> None:
        import torch
        from transformers import AutoProcessor, SamModel

        self.options = o = options or SamOptions()
        path = resolve_checkpoint("segment/sam", o.checkpoint, resources, "sam", TRANSFORMERS_FILES,
                                  "a transformers SAM checkpoint such as facebook/sam-vit-base")
        self._torch = torch
        self.processor = AutoProcessor.from_pretrained(path)
        self.model = SamModel.from_pretrained(path).eval().to(resources.device)
        self.device = resources.device
        self._frame: weakref.ref[Frame] | None = None
        self._encoded: tuple[Any, dict[str, Any]] | None = None

    def _encode(self, frame: Frame) -> tuple[Any, dict[str, Any]]:
        if self._frame is None or self._frame() is not frame or self._encoded is None:
            inputs = self.processor(images=frame.rgb, return_tensors="pt")
            with self._torch.inference_mode():
                emb = self.model.get_image_embeddings(inputs["pixel_values"].to(self.device))
            self._frame, self._encoded = weakref.ref(frame), (emb, dict(inputs))
        return self._encoded

    def reset(self) -> None:
        self._frame, self._encoded = None, None

    def snapshot(self) -> object:
        """Nothing: the only state is the last frame's image embedding, made again when needed."""
        return None

    def restore(self, state: object) -> None:
        self.reset()

    def __call__(self, frame: Frame, detection: Detection) -> Mask:
        emb, image_inputs = self._encode(frame)
        prompt = self.processor(images=frame.rgb, input_boxes=[[list(detection.box)]], return_tensors="pt")
        with self._torch.inference_mode():
            out = self.model(image_embeddings=emb, input_boxes=prompt["input_boxes"].to(self.device),
                             multimask_output=True)
        masks = self.processor.image_processor.post_process_masks(
            out.pred_masks.cpu(), image_inputs["original_sizes"], image_inputs["reshaped_input_sizes"],
            mask_threshold=self.options.mask_threshold)[0]  # boxes x candidates x H x W
        best = int(out.iou_scores[0, 0].argmax())
        pixels = masks[0, best].numpy().astype(bool)
        if self.options.clip_to_box:
            h, w = pixels.shape
            x0, y0, x1, y1 = detection.box
            gx, gy = 0.05 * (x1 - x0) + 1, 0.05 * (y1 - y0) + 1
            keep = np.zeros_like(pixels)
            keep[max(0, int(y0 - gy)):min(h, int(np.ceil(y1 + gy))), max(0, int(x0 - gx)):min(w, int(np.ceil(x1 + gx)))] = True
            pixels &= keep
        return Mask(pixels)
