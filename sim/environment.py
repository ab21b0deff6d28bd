"""The Environment protocol every simulator implements (built-in now, AirSim later), and its types."""

from __future__ import annotations

import math

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from mission.frame import Frame, Pose
from mission.maps import PriorMaps
from mission.schema import Scenario


@dataclass(frozen=True)
class FlyPath:
    """Fly through ENU waypoints (x, y, z) in order at up to `speed_mps`; a heading may be fixed."""

    waypoints: tuple[tuple[float, float, float], ...]
    speed_mps: float
    yaw: float | None = None

    def __post_init__(self) -> None:
        if not self.waypoints:
            raise ValueError("FlyPath needs at least one waypoint")
        for i, w in enumerate(self.waypoints):
            if len(w) != 3 or not all(math.isfinite(float(v)) for v in w):
                raise ValueError(f"FlyPath waypoint {i} must be a finite (x, y, z) triple, got {w!r}")
        if not (math.isfinite(self.speed_mps) and self.speed_mps > 0):
            raise ValueError(f"FlyPath speed must be a finite number > 0 m/s, got {self.speed_mps!r}")
        if self.yaw is not None and not math.isfinite(self.yaw):
            raise ValueError(f"FlyPath yaw must be finite or None, got {self.yaw!r}")


@dataclass(frozen=True)
class Hover:
    """Stop and hold position."""


Command = FlyPath | Hover


@dataclass(frozen=True)
class KOZEvent:
    """The UAV entered (or left) a keep-out zone at simulated time t."""

    koz_id: str
    t: float
    x: float
    y: float
    entered: bool


@dataclass(frozen=True)
class Collision:
    """The UAV hit static geometry (building, tree, fence) at simulated time t."""

    t: float
    x: float
    y: float
    z: float


@dataclass(frozen=True)
class StepResult:
    """What happened during one `step`: the time and pose after it, KOZ events and collisions."""

    t: float
    pose: Pose
    koz_events: tuple[KOZEvent, ...] = field(default=())
    collisions: tuple[Collision, ...] = field(default=())
    idle: bool = False


@runtime_checkable
class Environment(Protocol):
    """A world the UAV flies in: reset to a scenario, command, advance time, read frames."""

    def reset(self, scenario: Scenario) -> Frame:
        """Load the scenario, put the UAV at its start at t = 0 and return the first frame."""
        ...

    def command(self, command: Command) -> None:
        """Replace the current flight command."""
        ...

    def step(self, dt: float) -> StepResult:
        """Advance simulated time by dt seconds under the current command."""
        ...

    def frame(self) -> Frame:
        """The camera frame at the current time and pose."""
        ...

    @property
    def time_s(self) -> float:
        """Simulated seconds since reset (0 before the first reset)."""
        ...

    def pose(self) -> Pose:
        """Current UAV pose (a method: for a remote simulator it is a query)."""
        ...

    def prior_maps(self) -> PriorMaps:
        """The voxel occupancy grid and BEV map given to the world model."""
        ...

    def close(self) -> None:
        """Release resources."""
        ...
