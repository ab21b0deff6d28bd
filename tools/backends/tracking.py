"""Backends of `track`: OC-SORT (default) and none (every detection a new object, the ablation)."""

from __future__ import annotations

from mission.frame import Frame

from ..ocsort import NoTracker, OCSort, OCSortConfig
from ..registry import backend
from ..toolkit import ToolResources
from ..types import Detection, Track


@backend("track", "ocsort", options=OCSortConfig)
class OCSortTrack:
    """OC-SORT (Cao et al., CVPR 2023): Kalman boxes with observation-centric re-update, momentum, recovery."""

    def __init__(self, options: OCSortConfig | None, resources: ToolResources) -> None:
        self.tracker = OCSort(options or OCSortConfig())

    def __call__(self, frame: Frame, detections: list[Detection]) -> list[Track]:
        return self.tracker.update(detections)

    def reset(self) -> None:
        self.tracker.reset()


@backend("track", "none")
class NoTrack:
    """Tracking off: every detection is a new object with a fresh id."""

    def __init__(self, options: None, resources: ToolResources) -> None:
        self.tracker = NoTracker()

    def __call__(self, frame: Frame, detections: list[Detection]) -> list[Track]:
        return self.tracker.update(detections)

    def reset(self) -> None:
        self.tracker.reset()
