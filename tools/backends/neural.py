"""The default perception backends: CarNet, trained in the simulator (`neusis train perception`).

One network serves find, segment and both classifiers: car masks from its decoder, instances cut
at depth discontinuities, colour and type from linear probes on its pooled features (the paper's
linear probing). The network runs once per frame; the backends of a Toolkit share it. CarNet's runtime (and
torch) loads when a backend is made, not when the registry discovers this module.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mission.frame import Frame

from ..registry import backend
from ..toolkit import CARNET_WEIGHTS, ToolResources, weights_file
from ..types import Detection, Mask, ScoredLabels
from .classical import CAR_WORDS

if TYPE_CHECKING:
    from ..carnet.runtime import CarNetRuntime

DEFAULT_WEIGHTS = CARNET_WEIGHTS


class NeuralOptions(BaseModel):
    """Where the weights are and how instances are cut."""

    model_config = ConfigDict(extra="forbid")

    weights: str = Field(DEFAULT_WEIGHTS, description="file name in ToolResources.weights_dir, or a path")
    threshold: float = Field(0.5, gt=0, lt=1, description="car probability that makes a pixel a car pixel")
    min_pixels: int = Field(12, ge=1)
    int8: bool = Field(False, description="run CarNet quantised to int8 (`NAME.int8.pt` beside the weights, made by "
                                          "`neusis train int8`); set it for all four neural backends alike")


class _Neural:
    def __init__(self, options: NeuralOptions | None, resources: ToolResources) -> None:
        o = options or NeuralOptions()
        path = weights_file(o.weights, resources.weights_dir)
        key = f"carnet:{path}:{o.threshold}:{o.min_pixels}:{o.int8}"
        if key not in resources.shared:
            from ..carnet.runtime import load_runtime

            rt = load_runtime(path, resources.device, o.int8)
            rt.threshold, rt.min_pixels = o.threshold, o.min_pixels
            resources.shared[key] = rt
        self.runtime: CarNetRuntime = resources.shared[key]

    def prefetch(self, frame: Frame) -> None:
        """Start CarNet on a frame before a program asks (`Toolkit.prefetch`); the four backends share the run."""
        self.runtime.prefetch(frame)


def _scored(probs: dict[str, float], wanted: list[str]) -> ScoredLabels:
    """The probe's probabilities restricted to the labels asked for (uniform when it knows none)."""
    if not wanted:
        raise ValueError("need at least one label")
    raw = [probs.get(w.lower(), 0.0) + 1e-6 for w in wanted]
    total = sum(raw)
    return ScoredLabels({w: r / total for w, r in zip(wanted, raw)})


@backend("find", "neural", options=NeuralOptions)
class NeuralFind(_Neural):
    """Cars found by CarNet (mask components cut at depth edges), best first."""

    def __call__(self, frame: Frame, object_name: str) -> list[Detection]:
        if object_name.lower() not in CAR_WORDS:
            return []
        return [Detection(i.box, min(max(i.score, 0.0), 1.0), object_name) for i in self.runtime.analyse(frame)]


@backend("segment", "neural", options=NeuralOptions)
class NeuralSegment(_Neural):
    """CarNet's mask of the instance that overlaps the detection most (empty if none)."""

    def __call__(self, frame: Frame, detection: Detection) -> Mask:
        inst = self.runtime.instance_for(frame, detection.box)
        if inst is None:
            return Mask(np.zeros(frame.depth.shape, dtype=bool))
        return Mask(inst.mask)


@backend("classify_object_attributes", "neural", options=NeuralOptions)
class NeuralColour(_Neural):
    """Linear probe on CarNet's pooled features: colour probabilities."""

    def __call__(self, frame: Frame, detection: Detection, attributes: list[str]) -> ScoredLabels:
        inst = self.runtime.instance_for(frame, detection.box)
        return _scored(self.runtime.classify(inst, "color") if inst is not None else {}, list(attributes))


@backend("classify_object_types", "neural", options=NeuralOptions)
class NeuralType(_Neural):
    """Linear probe on CarNet's pooled features: type probabilities."""

    def __call__(self, frame: Frame, detection: Detection, types: list[str]) -> ScoredLabels:
        inst = self.runtime.instance_for(frame, detection.box)
        return _scored(self.runtime.classify(inst, "type") if inst is not None else {}, list(types))
