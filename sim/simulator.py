"""The built-in simulator: a ray-cast suburban world, a point-mass UAV and a gimballed camera."""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mission.frame import CameraIntrinsics, CameraPose, Frame, Pose
from mission.layout import Layout, ROAD_WIDTH_M, SIDEWALK_WIDTH_M
from mission.maps import PriorMaps
from mission.schema import Scenario
from mission.world import ResolvedWorld, resolve_world

from .environment import (BUILTIN_ENVIRONMENT, CameraSpec, Collision, Command, EnvironmentSettings, environment, FlyPath, Hover, KOZEvent, StepResult,
                          TruthObject)
from .keep_out import KOZWatch
from .lighting import Conditions, conditions_for
from .navigation import NavigationErrorConfig, NavigationTrack
from .prior_maps import prior_maps
from .render import Renderer
from .scene import SceneMesh, build_scene
from .uav import PointMassUAV, UAVLimits, UAVState, _wrap


class SimConfig(BaseModel):
    """Settings of the built-in simulator (camera, gimbal, rendering, flight envelope)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    width: int = Field(320, ge=8, le=4096)
    height: int = Field(240, ge=8, le=4096)
    hfov_deg: float = Field(90.0, gt=5, lt=175)
    gimbal_pitch_deg: float = Field(-50.0, ge=-90, le=30)
    segmentation: bool = Field(False, description="fill Frame.seg (for oracles and scoring; not for the agent)")
    sensor_noise: bool = True
    shadow_resolution_m: float = Field(0.3, gt=0.05, le=5)
    render_threads: int = Field(2, ge=1, le=64)
    render_nice: int = Field(0, ge=0, le=19, description="added to the render threads' nice value (Linux; "
                             "elsewhere ignored): they yield the cores to the agent's tools while the loop renders "
                             "the next frame ahead; pixels do not change")
    physics_dt_s: float = Field(0.05, gt=0, le=0.1)
    uav: UAVLimits = UAVLimits()
    navigation_error: NavigationErrorConfig | None = Field(
        None, description="the UAV's pose estimate drifts from its true pose (`sim.navigation`): poses and frames carry "
        "the estimate, and a path's waypoints are placed by the estimate at the command's time; renders, KOZs and "
        "collisions are true, and steps carry the true pose for scoring; None: the estimate is exact")


def street_lamps(layout: Layout, spacing_m: float = 32.0) -> np.ndarray:
    """Street-light positions (N x 2): along every road, alternating sides, on the sidewalk."""
    out = []
    off = ROAD_WIDTH_M / 2 + SIDEWALK_WIDTH_M / 2
    for p in layout.patches:
        if p.kind != "road":
            continue
        b = p.box
        ux, uy = math.cos(b.yaw), math.sin(b.yaw)
        for k, s in enumerate(np.arange(-b.length / 2 + spacing_m / 2, b.length / 2, spacing_m)):
            side = 1.0 if k % 2 else -1.0
            out.append((b.cx + s * ux - side * off * uy, b.cy + s * uy + side * off * ux))
    return np.array(out, dtype=np.float64).reshape(-1, 2)


@dataclass(frozen=True)
class _Checkpoint:
    """The simulator's dynamic state: the UAV (a private copy), time, frame counter, KOZ and collision flags."""

    episode: object
    uav: PointMassUAV
    t: float
    frame_index: int
    inside: frozenset[str]
    colliding: bool


class BuiltinSimulator:
    """The default `Environment`, with `GroundTruth`, `CameraViews` and `Rewindable`: renders RGB, depth and
    instance ids."""

    def __init__(self, config: SimConfig | None = None) -> None:
        self.config = config or SimConfig()
        self.intrinsics = CameraIntrinsics.from_fov(self.config.width, self.config.height,
                                                     math.radians(self.config.hfov_deg))
        self._camera = CameraSpec(self.intrinsics, self.config.hfov_deg, self.config.gimbal_pitch_deg)
        self._scenario: Scenario | None = None
        self._nav: NavigationTrack | None = None
        self._renderer: Renderer | None = None
        self._uav: PointMassUAV | None = None
        self._t = 0.0
        self._frame_index = 0
        self._episode = object()  # a new one per reset: checkpoints of an earlier episode are refused

    # -- set-up -----------------------------------------------------------------------------
    def reset(self, scenario: Scenario) -> Frame:
        """Build the scenario's world and put the UAV at the start, at t = 0."""
        self.close()
        self._scenario = scenario
        self.world: ResolvedWorld = resolve_world(scenario)
        self.mesh: SceneMesh = build_scene(self.world, scenario.world.seed)
        self.conditions: Conditions = conditions_for(scenario.world.weather, scenario.world.time_of_day,
                                                     scenario.world.seed)
        self._renderer = Renderer(self.mesh, self.conditions, scenario.world.seed, scenario.world.size_m / 2,
                                  street_lamps(self.world.layout), self.config.shadow_resolution_m,
                                  self.config.render_threads, self.config.render_nice)
        self._maps = prior_maps(self.world.layout)
        s = scenario.mission.start
        self._kozs = KOZWatch(scenario.mission.kozs, s.x, s.y)
        self._uav = PointMassUAV(UAVState(np.array([s.x, s.y, s.z], dtype=np.float64), yaw=s.yaw), self.config.uav)
        self._colliding = False
        self._t = 0.0
        self._frame_index = 0
        self._episode = object()
        nav = self.config.navigation_error
        self._nav = None if nav is None else NavigationTrack(nav, scenario.world.seed, scenario.mission.time_limit_s)
        return self.frame()

    def _require(self) -> Renderer:
        if self._renderer is None:
            raise RuntimeError("BuiltinSimulator: call reset(scenario) first")
        return self._renderer

    def _flying(self) -> PointMassUAV:
        self._require()
        assert self._uav is not None
        return self._uav

    # -- rewinding (Rewindable) -----------------------------------------------------------------
    def checkpoint(self) -> _Checkpoint:
        """The dynamic state now; rendering is a function of it (the sensor noise of the frame counter)."""
        return _Checkpoint(self._episode, copy.deepcopy(self._flying()), self._t, self._frame_index,
                           frozenset(self._kozs.inside), self._colliding)

    def restore(self, checkpoint: object) -> None:
        """Go back to a checkpoint taken since the last reset."""
        self._flying()
        if not isinstance(checkpoint, _Checkpoint) or checkpoint.episode is not self._episode:
            raise ValueError("restore: not a checkpoint of this simulator since its last reset")
        self._uav = copy.deepcopy(checkpoint.uav)
        self._t, self._frame_index = checkpoint.t, checkpoint.frame_index
        self._kozs.inside, self._colliding = set(checkpoint.inside), checkpoint.colliding

    # -- control ----------------------------------------------------------------------------
    def command(self, command: Command) -> None:
        """Replace the current flight command."""
        self._require()
        uav = self._flying()
        if isinstance(command, FlyPath):  # FlyPath validates itself on construction
            dx, dy, dyaw = self._error()  # placed by the estimate at the command's time (open loop after it)
            yaw = None if command.yaw is None else command.yaw - dyaw
            uav.set_path([np.array(w, dtype=np.float64) - (dx, dy, 0.0) for w in command.waypoints],
                         command.speed_mps, yaw)
        elif isinstance(command, Hover):
            uav.set_path([], uav.limits.max_speed_mps)
        else:
            raise TypeError(f"unknown command {command!r}")

    def step(self, dt: float) -> StepResult:
        """Advance simulated time by dt seconds; report KOZ entries/exits and collisions on the way."""
        uav = self._flying()
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be a finite number >= 0, got {dt}")
        events: list[KOZEvent] = []
        hits: list[Collision] = []
        n = max(1, int(math.ceil(dt / self.config.physics_dt_s))) if dt > 0 else 0
        t0 = self._t
        for k in range(n):
            before = uav.state.position.copy()
            uav.step(dt / n)
            self._t = t0 + dt * (k + 1) / n  # no drift from summing sub-steps
            p = uav.state.position
            events += self._kozs.move(before, p, self._t)
            colliding = bool(self._maps.occupancy.is_occupied(p[None])[0]) or p[2] < 0.0
            if colliding and not self._colliding:
                hits.append(Collision(self._t, float(p[0]), float(p[1]), float(p[2])))
            self._colliding = colliding
        return StepResult(self._t, self.pose(), tuple(events), tuple(hits), idle=uav.idle,
                          true_pose=None if self._nav is None else self.true_pose())

    # -- sensing ----------------------------------------------------------------------------
    @property
    def camera(self) -> CameraSpec:
        """Intrinsics, field of view and gimbal pitch of the simulated camera."""
        return self._camera

    @property
    def time_s(self) -> float:
        return self._t

    def _error(self) -> tuple[float, float, float]:
        """The navigation error now (dx, dy, dyaw; zero without `navigation_error`)."""
        return (0.0, 0.0, 0.0) if self._nav is None else self._nav.at(self._t)

    def true_pose(self) -> Pose:
        """The UAV's true pose (for scoring and tests; the agent gets `pose`)."""
        return self._flying().state.pose()

    def pose(self) -> Pose:
        """Current UAV pose, as the UAV estimates it (the true pose without `navigation_error`)."""
        p = self.true_pose()
        if self._nav is None:
            return p
        dx, dy, dyaw = self._error()
        return Pose(p.x + dx, p.y + dy, p.z, _wrap(p.yaw + dyaw))

    def _camera_at(self, p: Pose) -> CameraPose:
        return CameraPose.from_angles(p.x, p.y, p.z, p.yaw, math.radians(self.config.gimbal_pitch_deg))

    def camera_pose(self) -> CameraPose:
        """The camera's pose: at the UAV, along its yaw, tilted by the gimbal pitch (as estimated, like `pose`)."""
        return self._camera_at(self.pose())

    def frame(self) -> Frame:
        """Render the camera frame at the current pose and time: seen from the true pose, stamped with the
        estimated one."""
        true = self.true_pose()
        f = self.render(self._camera_at(true), pose=true)
        if self._nav is None:
            return f
        believed = self.pose()
        return dataclasses.replace(f, pose=believed, camera=self._camera_at(believed))

    def render(self, camera: CameraPose, pose: Pose | None = None, *, t: float | None = None,
               index: int | None = None) -> Frame:
        """Render a frame from any camera pose, stamped `t` and `index` (defaults: now, the next index).

        The sensor noise is drawn from the simulator's own frame counter, so stamping never changes pixels."""
        renderer = self._require()
        out = renderer.render(camera, self.intrinsics, self._frame_index, noise=self.config.sensor_noise)
        if pose is None:
            pos = camera.position
            fwd = camera.rotation[:, 2]
            pose = Pose(float(pos[0]), float(pos[1]), float(pos[2]), math.atan2(fwd[1], fwd[0]))
        frame = Frame(index=self._frame_index if index is None else index, t=self._t if t is None else t,
                      rgb=out.rgb, depth=out.depth, pose=pose, camera=camera,
                      intrinsics=self.intrinsics, seg=out.seg if self.config.segmentation else None)
        self._frame_index += 1
        return frame

    def prior_maps(self) -> PriorMaps:
        """BEV class map and voxel occupancy of the static world (cars excluded)."""
        self._require()
        return self._maps

    def truth_objects(self) -> tuple[TruthObject, ...]:
        """Every object with a segmentation id; cars with their spec (for oracles and scoring only)."""
        self._require()
        cars = {c.id: c for c in self.world.cars}
        return tuple(TruthObject(o.id, o.name, o.kind, cars.get(o.name) if o.kind == "car" else None)
                     for o in self.mesh.objects)

    def object_names(self) -> dict[int, str]:
        """Segmentation id -> object name (car ids for cars); for oracles and scoring only."""
        return {o.seg_id: o.name for o in self.truth_objects()}

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._uav = None


@environment(BUILTIN_ENVIRONMENT)
def builtin_environment(settings: EnvironmentSettings) -> BuiltinSimulator:
    """The built-in ray-cast simulator: offline, with ground truth (segmentation) and free camera views.

    `settings.options` may set any other `SimConfig` field (e.g. `hfov_deg`, `gimbal_pitch_deg`)."""
    taken = sorted({"width", "height", "segmentation"} & set(settings.options))
    if taken:
        raise ValueError(f"environment_options: {', '.join(taken)} come from the configuration's width, height and "
                         "perception, not from the options")
    return BuiltinSimulator(SimConfig(**{**settings.options, "width": settings.width, "height": settings.height,
                                         "segmentation": settings.ground_truth}))
