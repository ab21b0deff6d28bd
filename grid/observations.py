"""What GRiD hands the world model: per-frame observations of objects, merged across the EOIs' programs."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from mission.frame import CameraPose, Pose
from reasoner.program import ProgramError
from tools.types import Detection, Point3D, ScoredLabels


def summed_seconds(parts: Iterable[Mapping[str, float]]) -> dict[str, float]:
    """Seconds by name (per tool, per loop component) of several runs or ticks added up, names in first-seen order."""
    out: dict[str, float] = {}
    for part in parts:
        for k, v in part.items():
            out[k] = out.get(k, 0.0) + v
    return out


@dataclass(frozen=True)
class Observation:
    """One object in one frame: where it is, what it looks like, its track id, and how well it matches each EOI.

    `matches[eoi]` is the exact probability of the EOI's formula under `colors` and `types`; it is
    present for the EOIs whose program reported the object."""

    frame_index: int
    t: float
    detection: Detection
    point: Point3D
    colors: ScoredLabels | None
    types: ScoredLabels | None
    track_id: int | None
    matches: Mapping[str, float]
    camera: CameraPose
    pose: Pose


@dataclass(frozen=True)
class FrameObservations:
    """Everything GRiD learnt from one frame, with the programs' errors and timings."""

    frame_index: int
    t: float
    camera: CameraPose
    pose: Pose
    observations: tuple[Observation, ...]
    errors: Mapping[str, ProgramError] = field(default_factory=dict)
    fallbacks: tuple[str, ...] = ()
    """EOIs whose program failed on this frame and were switched to the fallback program."""
    seconds: float = 0.0
    program_seconds: Mapping[str, float] = field(default_factory=dict)
    tool_seconds: Mapping[str, float] = field(default_factory=dict)
    """Seconds per tool over every program's run (a tool result shared within the frame counted once)."""
