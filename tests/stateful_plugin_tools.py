"""A `track` backend that keeps state with `reset()` but cannot save it (no `snapshot()`), for the test that
such a backend turns off GRiD's running ahead. Loaded with `ToolConfig(modules=["tests.stateful_plugin_tools"])`."""

from __future__ import annotations

from mission.frame import Frame
from tools.registry import backend
from tools.toolkit import ToolResources
from tools.types import Detection, Track


@backend("track", "reset-only")
class ResetOnlyTrack:
    """Every detection a new track, ids counting up over the mission (state without a snapshot)."""

    def __init__(self, options: None, resources: ToolResources) -> None:
        self.next_id = 1

    def __call__(self, frame: Frame, detections: list[Detection]) -> list[Track]:
        tracks = [Track(self.next_id + i, d.box, 0, 1, 0, d) for i, d in enumerate(detections)]
        self.next_id += len(detections)
        return tracks

    def reset(self) -> None:
        self.next_id = 1
