"""CLIP colour and type classifiers (transformers CLIPModel or open_clip): zero-shot prompts or a linear probe.

Zero-shot: the crop's embedding against one prompt per label ("a photo of a red car."), softmax of
the scaled cosine similarities. Linear probe: a `LinearProbe` file fitted on the same encoder's
crop embeddings (`neusis train clip-probe`), used when the option `probe` names one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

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


@dataclass(frozen=True)
class ClipLibrary:
    """One CLIP implementation: its backend name (also the checkpoint sub-folder), files and loader."""

    backend: str
    title: str
    files: tuple[tuple[str, ...], ...]
    example: str
    load: Callable[[Path, str], ImageTextEncoder]


@dataclass(frozen=True)
class ClipTask:
    """One classification tool: what it classifies, and its default zero-shot prompt."""

    tool: str
    what: str
    template: str


OPENCLIP_FILES = (("open_clip_config.json",),
                  ("open_clip_model.safetensors", "open_clip_pytorch_model.safetensors", "open_clip_pytorch_model.bin",
                   "model.safetensors", "pytorch_model.bin"))

TRANSFORMERS_CLIP = ClipLibrary("clip", "transformers", TRANSFORMERS_FILES,
                                "a transformers CLIP checkpoint such as openai/clip-vit-base-patch32", HFClipEncoder)
OPEN_CLIP = ClipLibrary("openclip", "open_clip", OPENCLIP_FILES,
                        "an open_clip hf-hub checkpoint folder such as laion/CLIP-ViT-B-32-laion2B-s34B-b79K",
                        OpenClipEncoder)
ATTRIBUTES = ClipTask("classify_object_attributes", "colour", ATTRIBUTE_TEMPLATE)
TYPES = ClipTask("classify_object_types", "vehicle type", TYPE_TEMPLATE)


def clip_classifier(task: ClipTask, library: ClipLibrary, options: ClipOptions | None,
                    resources: ToolResources) -> ClipClassifier:
    """The classifier a CLIP backend runs: the library's encoder of the checkpoint, the task's prompt."""
    o = options or ClipOptions()
    path = resolve_checkpoint(f"{task.tool}/{library.backend}", o.checkpoint, resources, library.backend,
                              library.files, library.example)
    encoder = shared_encoder(resources, f"{library.backend}:{path}", lambda: library.load(path, resources.device))
    return ClipClassifier(encoder, o.template or task.template, o.margin, _probe(o.probe, path))


class _ClipBackend:
    """A CLIP backend: `task` and `library` are set by `_register`."""

    task: ClassVar[ClipTask]
    library: ClassVar[ClipLibrary]

    def __init__(self, options: ClipOptions | None, resources: ToolResources) -> None:
        self.classify = clip_classifier(self.task, self.library, options, resources)


class _Colour(_ClipBackend):
    """The colour tool's call signature."""

    task = ATTRIBUTES

    def __call__(self, frame: Frame, detection: Detection, attributes: list[str]) -> ScoredLabels:
        return self.classify(frame, detection, attributes)


class _Type(_ClipBackend):
    """The type tool's call signature."""

    task = TYPES

    def __call__(self, frame: Frame, detection: Detection, types: list[str]) -> ScoredLabels:
        return self.classify(frame, detection, types)


def _register(name: str, base: type[_ClipBackend], library: ClipLibrary) -> type[_ClipBackend]:
    """The backend `library.backend` of the base's tool (the tool's call signature comes from `base`)."""
    doc = f"CLIP ({library.title}) {base.task.what} of the detection's crop: zero-shot prompts or a linear probe."
    cls = type(name, (base,), {"library": library, "__doc__": doc, "__module__": __name__, "__qualname__": name})
    return backend(base.task.tool, library.backend, options=ClipOptions)(cls)


ClipColour = _register("ClipColour", _Colour, TRANSFORMERS_CLIP)
ClipType = _register("ClipType", _Type, TRANSFORMERS_CLIP)
OpenClipColour = _register("OpenClipColour", _Colour, OPEN_CLIP)
OpenClipType = _register("OpenClipType", _Type, OPEN_CLIP)
