"""The Environment protocol every world implements (built-in simulator now, AirSim later), and its types.

`Environment` is the only door through which the mission loop reaches a world. Two optional
capabilities sit beside it: `GroundTruth` (what the world really holds, for oracle tools and
scoring only), `CameraViews` (frames from any camera pose without flying there, for
evaluation and training flights) and `Rewindable` (save the dynamic state and go back to it: the
loop steps such a world one frame ahead while the agent works). Check for them with
`isinstance(env, GroundTruth)`.
"""

from __future__ import annotations

import math

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar, runtime_checkable

from mission.frame import CameraIntrinsics, CameraPose, Frame, Pose
from mission.layout import CarSpec
from mission.maps import PriorMaps
from mission.plugins import Plugins, plugin
from mission.schema import Scenario

F = TypeVar("F", bound=Callable[..., Any])

#: Modules scanned for environments by default.
ENVIRONMENT_MODULES = ("sim",)
#: The built-in simulator's registered name: the default environment.
BUILTIN_ENVIRONMENT = "builtin"


def environment(name: str) -> Callable[[F], F]:
    """Mark `factory(settings: EnvironmentSettings) -> Environment` as the environment called `name`."""
    return plugin("environment", name)


def environments(extra: Iterable[str] = ()) -> Plugins:
    """The environments in sim/ and in the `extra` modules."""
    return Plugins.discover("environment", (*ENVIRONMENT_MODULES, *extra))


@dataclass(frozen=True)
class EnvironmentSettings:
    """What the mission configuration asks of any environment: image size, ground truth for oracles, and the
    environment's own options (`RunConfig.environment_options`: each factory validates its own)."""

    width: int = 320
    height: int = 240
    ground_truth: bool = False
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CameraSpec:
    """The UAV's camera as the agent knows it: pinhole intrinsics, horizontal field of view, gimbal pitch."""

    intrinsics: CameraIntrinsics
    hfov_deg: float
    pitch_deg: float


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
    true_pose: Pose | None = None
    """The true pose where `pose` is only the UAV's estimate (a simulator's navigation error), for scoring and
    never for the agent; None: `pose` is true, or the environment does not know better."""


@runtime_checkable
class Environment(Protocol):
    """A world the UAV flies in: reset to a scenario, command, advance simulated time, read frames.

    KOZ entries and collisions come back from `step` as events; the loop never asks the world
    anything else (no ground truth, no teleporting: those are the optional capabilities below)."""

    @property
    def camera(self) -> CameraSpec:
        """The camera's intrinsics and mounting (known before `reset`)."""
        ...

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


@dataclass(frozen=True)
class TruthObject:
    """One object of the world as it really is: its segmentation id, name, kind and, for a car, its spec."""

    seg_id: int
    name: str
    kind: str
    car: CarSpec | None = None


@runtime_checkable
class GroundTruth(Protocol):
    """An environment that knows what its world holds (for oracle tools and scoring, never for the agent).

    Its frames carry `Frame.seg` (object ids) when it was built with segmentation."""

    def truth_objects(self) -> tuple[TruthObject, ...]:
        """Every object with a segmentation id (after `reset`)."""
        ...


@runtime_checkable
class CameraViews(Protocol):
    """An environment that renders a frame from any camera pose without flying there (scripted flights)."""

    def render(self, camera: CameraPose, pose: Pose | None = None, *, t: float | None = None,
               index: int | None = None) -> Frame:
        """The frame seen from `camera`, stamped with time `t` and `index` (defaults: now, the next index)."""
        ...


@runtime_checkable
class Rewindable(Protocol):
    """An environment that saves its dynamic state (UAV, time, frame counter) and goes back to it.

    The mission loop uses it to step and render the next frame while the agent works on the current
    one, and rewinds when the agent's decision (a new plan) changes that step; the flight is the
    same as without it. `restore` may be called more than once with the same checkpoint."""

    def checkpoint(self) -> object:
        """The dynamic state now (after `reset`)."""
        ...

    def restore(self, checkpoint: object) -> None:
        """Go back to a state from this environment's `checkpoint` (since the last `reset`)."""
        ...
