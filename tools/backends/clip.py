"""CLIP colour and type classifiers (transformers CLIPModel or open_clip): zero-shot prompts or a linear probe.

Zero-shot: the crop's embedding against one prompt per label ("a photo of a red car."), softmax of
the scaled cosine similarities. Linear probe: a `LinearProbe` file fitted on the same encoder's
crop embeddings (`neusis train clip-probe`), used when the option `probe` names one.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mission.frame import Frame

from ..api import crop as crop_box
from ..foundation.checkpoint import TRANSFORMERS_FILES, resolve_checkpoint
from ..foundation.encoders import HFClipEncoder, ImageTextEncoder, OpenClipEncoder
from ..foundation.probe import LinearProbe
from ..registry import backend
from ..toolkit import ToolResources
from ..types import Detection, ScoredLabels

ATTRIBUTE_TEMPLATE = "a photo of a {} car."
TYPE_TEMPLATE = "a photo of a {}."


class ClipOptions(BaseModel):
    """Which checkpoint, which head, and how the crop is cut."""

    model_config = ConfigDict(extra="forbid")

    checkpoint: str | None = Field(None, description="checkpoint directory (absolute, or under ToolResources.checkpoint_dir)")
    probe: str | None = Field(None, description="linear-probe .npz for this tool (else zero-shot prompts)")
    template: str | None = Field(None, description="zero-shot prompt with one '{}' for the label")
    margin: float = Field(0.1, ge=0, le=1, description="context added around the box, as a fraction of its size")


def crop(frame: Frame, detection: Detection, margin: float) -> np.ndarray:
    """The `crop` tool's pixels, padded (edge values) to at least 2 x 2 for the image processors."""
    px = crop_box(frame, detection, margin)
    h, w = px.shape[:2]
    if h < 2 or w < 2:
        px = np.pad(px, ((0, max(0, 2 - h)), (0, max(0, 2 - w)), (0, 0)), mode="edge")
    return np.ascontiguousarray(px)


class ClipClassifier:
    """Zero-shot or probed labels of a detection's crop, for any `ImageTextEncoder`."""

    def __init__(self, encoder: ImageTextEncoder, template: str, margin: float, probe: LinearProbe | None) -> None:
        if template.count("{}") != 1:
            raise ValueError(f"a prompt template needs exactly one '{{}}' for the label, got {template!r}")
        self.encoder, self.template, self.margin, self.probe = encoder, template, margin, probe
        self._text: dict[str, np.ndarray] = {}

    def _texts(self, labels: list[str]) -> np.ndarray:
        missing = [lab for lab in labels if lab not in self._text]
        if missing:
            for lab, e in zip(missing, self.encoder.encode_texts([self.template.format(m) for m in missing])):
                self._text[lab] = e
        return np.stack([self._text[lab] for lab in labels])

    def __call__(self, frame: Frame, detection: Detection, labels: list[str]) -> ScoredLabels:
        if not labels:
            raise ValueError("need at least one label")
        image = self.encoder.encode_images([crop(frame, detection, self.margin)])
        if self.probe is None:
            return ScoredLabels.from_scores(labels, self.encoder.logit_scale * (self._texts(labels) @ image[0]))
        logits = self.probe.logits(image)[0]
        known = {lab: float(v) for lab, v in zip(self.probe.labels, logits)}
        top = max(known.values())
        raw = np.array([np.exp(known[lab.lower()] - top) if lab.lower() in known else 0.0 for lab in labels]) + 1e-6
        return ScoredLabels({lab: float(v) for lab, v in zip(labels, raw / raw.sum())})


def shared_encoder(resources: ToolResources, key: str, build: Callable[[], ImageTextEncoder]) -> ImageTextEncoder:
    """One loaded encoder per checkpoint and Toolkit (colour and type share it)."""
    if key not in resources.shared:
        resources.shared[key] = build()
    return resources.shared[key]


def _probe(value: str | None, checkpoint: Path) -> LinearProbe | None:
    if not value:
        return None
    path = Path(value).expanduser()
    return LinearProbe.load(path if path.is_absolute() else checkpoint / path)


def _hf(tool: str, options: ClipOptions | None, resources: ToolResources, default_template: str) -> ClipClassifier:
    o = options or ClipOptions()
    path = resolve_checkpoint(f"{tool}/clip", o.checkpoint, resources, "clip", TRANSFORMERS_FILES,
                              "a transformers CLIP checkpoint such as openai/clip-vit-base-patch32")
    encoder = shared_encoder(resources, f"hf-clip:{path}", lambda: HFClipEncoder(path, resources.device))
    return ClipClassifier(encoder, o.template or default_template, o.margin, _probe(o.probe, path))


OPENCLIP_FILES = (("open_clip_config.json",),
                  ("open_clip_model.safetensors", "open_clip_pytorch_model.safetensors", "open_clip_pytorch_model.bin",
                   "model.safetensors", "pytorch_model.bin"))


def _openclip(tool: str, options: ClipOptions | None, resources: ToolResources, default_template: str) -> ClipClassifier:
    o = options or ClipOptions()
    path = resolve_checkpoint(f"{tool}/openclip", o.checkpoint, resources, "openclip", OPENCLIP_FILES,
                              "an open_clip hf-hub checkpoint folder such as laion/CLIP-ViT-B-32-laion2B-s34B-b79K")
    encoder = shared_encoder(resources, f"open-clip:{path}", lambda: OpenClipEncoder(path, resources.device))
    return ClipClassifier(encoder, o.template or default_template, o.margin, _probe(o.probe, path))


@backend("classify_object_attributes", "clip", options=ClipOptions)
class ClipColour:
    """CLIP (transformers) colour of the detection's crop: zero-shot prompts or a linear probe."""

    def __init__(self, options: ClipOptions | None, resources: ToolResources) -> None:
        self.classify = _hf("classify_object_attributes", options, resources, ATTRIBUTE_TEMPLATE)

    def __call__(self, frame: Frame, detection: Detection, attributes: list[str]) -> ScoredLabels:
        return self.classify(frame, detection, attributes)


@backend("classify_object_types", "clip", options=ClipOptions)
class ClipType:
    """CLIP (transformers) vehicle type of the detection's crop: zero-shot prompts or a linear probe."""

    def __init__(self, options: ClipOptions | None, resources: ToolResources) -> None:
        self.classify = _hf("classify_object_types", options, resources, TYPE_TEMPLATE)

    def __call__(self, frame: Frame, detection: Detection, types: list[str]) -> ScoredLabels:
        return self.classify(frame, detection, types)


@backend("classify_object_attributes", "openclip", options=ClipOptions)
class OpenClipColour:
    """CLIP (open_clip) colour of the detection's crop: zero-shot prompts or a linear probe."""

    def __init__(self, options: ClipOptions | None, resources: ToolResources) -> None:
        self.classify = _openclip("classify_object_attributes", options, resources, ATTRIBUTE_TEMPLATE)

    def __call__(self, frame: Frame, detection: Detection, attributes: list[str]) -> ScoredLabels:
        return self.classify(frame, detection, attributes)


@backend("classify_object_types", "openclip", options=ClipOptions)
class OpenClipType:
    """CLIP (open_clip) vehicle type of the detection's crop: zero-shot prompts or a linear probe."""

    def __init__(self, options: ClipOptions | None, resources: ToolResources) -> None:
        self.classify = _openclip("classify_object_types", options, resources, TYPE_TEMPLATE)

    def __call__(self, frame: Frame, detection: Detection, types: list[str]) -> ScoredLabels:
        return self.classify(frame, detection, types)
