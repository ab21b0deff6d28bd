"""The AirSim / Cosys-AirSim `Environment`: the mission's UAV flown in Unreal over AirSim's msgpack-rpc API.

ENU is converted to NED here and nowhere else (`sim.airsim.frames`). Mission time is simulator time:
each `step(dt)` runs the paused simulator for dt seconds (`simContinueForTime`, in sub-steps of
`AirSimSettings.substep_s` at which KOZ crossings and collisions are checked), so settings.json needs
`"ClockType": "SteppableClock"`. The client is `cosysairsim` when importable, else `airsim`.
"""

from __future__ import annotations

import math
import tempfile
import time
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mission.frame import CameraIntrinsics, CameraPose, Frame, Pose
from mission.maps import BEVMap, GridSpec, OccupancyGrid, PriorMaps
from mission.schema import Scenario

from ..environment import (CameraSpec, Collision, Command, EnvironmentSettings, FlyPath, Hover, KOZEvent, StepResult,
                           environment)
from ..keep_out import KOZWatch
from .frames import Quaternion, enu_to_ned, enu_yaw_to_ned, ned_to_enu, ned_yaw_to_enu, quaternion_to_euler
from .images import ImageDecodeError, SegmentationColours, decode_bgr, decode_depth
from .voxels import VoxelRequest, occupancy_from_binvox

#: AirSim's ImageType codes (the same in airsim and cosysairsim).
SCENE, DEPTH_PLANAR, SEGMENTATION = 0, 1, 5
IMAGE_TYPES = {SCENE: "Scene", DEPTH_PLANAR: "DepthPlanar", SEGMENTATION: "Segmentation"}
#: AirSim's DrivetrainType codes.
MAX_DOF, FORWARD_ONLY = 0, 1
#: Speed of the flight from take-off to the mission's start (m/s).
START_SPEED_MPS = 5.0


class AirSimError(RuntimeError):
    """The AirSim server cannot be reached, refused a call, stopped answering, or does not match the mission."""


class AirSimSettings(BaseModel):
    """Where the AirSim server is and which vehicle and camera fly the mission."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    host: str = "127.0.0.1"
    port: int = Field(41451, ge=1, le=65535)
    vehicle: str = Field("", description="a vehicle name of settings.json 'Vehicles' ('' = the first one)")
    camera: str = Field("0", description="a camera name of that vehicle's 'Cameras' (or AirSim's '0')")
    timeout_s: float = Field(10.0, gt=0, description="a call with no answer within this time is an error")
    substep_s: float = Field(0.05, gt=0, le=1, description="KOZ crossings and collisions are checked this often "
                                                           "(simulated seconds; the built-in simulator's physics step)")
    sky_depth_m: float = Field(10000.0, gt=0, description="depth at or beyond this is sky (+inf)")
    start_timeout_s: float = Field(60.0, gt=0, description="reset, take-off and the flight to the mission start "
                                                          "may take this long")
    voxel_resolution_m: float | None = Field(1.0, gt=0, description="occupancy from simCreateVoxelGrid at this "
                                                                    "resolution (a server on this machine); None: none")
    voxel_height_m: float = Field(40.0, gt=0, description="the voxel grid spans the ground up to this height")
    voxel_timeout_s: float = Field(600.0, gt=0, description="simCreateVoxelGrid may take this long")


def client_module() -> ModuleType:
    """The AirSim client package: cosysairsim, else airsim."""
    try:
        import cosysairsim as module
    except ImportError:
        try:
            import airsim as module  # the older client (Microsoft AirSim, Colosseum)
        except ImportError:
            raise AirSimError("the AirSim environment needs the cosysairsim (or airsim) client: "
                              "pip install 'neusis[airsim]'") from None
    return module


def _rpc_errors() -> tuple[type[BaseException], type[BaseException], type[BaseException]]:
    """msgpackrpc's (timeout, transport, any RPC) error classes."""
    from msgpackrpc.error import RPCError, TimeoutError as RPCTimeout, TransportError

    return RPCTimeout, TransportError, RPCError


def _allow(future: Any, timeout_s: float) -> None:
    """Let a pending msgpackrpc call wait timeout_s seconds for its answer (the client counts whole seconds)."""
    if hasattr(future, "_timeout"):  # msgpackrpc has no public setter; the client's timeout is its default
        future._timeout = timeout_s


class AirSimEnvironment:
    """An `Environment` over an AirSim server (no ground truth, no free camera views, no rewinding).

    The NED origin is the vehicle's spawn point (settings.json X, Y, Z): place it at the scenario's ENU
    origin. `prior_maps` has the server's voxel occupancy at best, never BEV classes (see there)."""

    def __init__(self, settings: EnvironmentSettings, airsim: AirSimSettings | None = None) -> None:
        self.settings = settings
        self.airsim = airsim or AirSimSettings()
        self._module = client_module()
        self._timeout, self._transport, self._rpc_error = _rpc_errors()
        a = self.airsim
        self.address = f"{a.host}:{a.port}"
        self._client: Any = self._module.MultirotorClient(ip=a.host, port=a.port, timeout_value=a.timeout_s)
        self._scenario: Scenario | None = None
        self._kozs: KOZWatch | None = None
        self._t = 0.0
        self._frame_index = 0
        self._position = np.zeros(3)
        self._collision_stamp: Any = None
        self._move: Any = None  # the pending moveOnPath call; idle once it has answered
        self._idle = True
        self._seg: SegmentationColours | None = None
        self._maps: PriorMaps | None = None
        self._gone = False  # a call timed out or the connection failed: close() calls nothing more
        try:
            self._connect()
        except BaseException:
            self.close()
            raise

    # -- calls --------------------------------------------------------------------------------
    def _call(self, what: str, fn: Any, *args: Any, timeout_s: float | None = None) -> Any:
        """`fn(*args)`, with the client's errors as AirSimErrors that say what failed (timeout_s: the call's own)."""
        try:
            return fn(*args)
        except self._timeout as exc:
            self._gone = True
            waited = timeout_s or self.airsim.timeout_s
            raise AirSimError(f"the AirSim server at {self.address} did not answer {what} within {waited:g} s: "
                              f"the simulator stopped or hangs ({exc})") from None
        except self._transport as exc:
            self._gone = True
            raise AirSimError(f"cannot reach the AirSim server at {self.address} ({exc}): start the Unreal "
                              "environment with the AirSim plugin, or check host/port") from None
        except self._rpc_error as exc:
            raise AirSimError(f"the AirSim server at {self.address} refused {what}: {exc}") from None
        except OSError as exc:
            self._gone = True
            raise AirSimError(f"cannot reach the AirSim server at {self.address} ({exc}): start the Unreal "
                              "environment with the AirSim plugin, or check host/port") from None

    def _vehicle_error(self, exc: AirSimError) -> AirSimError:
        return AirSimError(f"vehicle {self.airsim.vehicle!r} is not on the AirSim server at {self.address}: name "
                           f"one of settings.json 'Vehicles' ({exc})")

    def _camera_error(self, detail: str) -> AirSimError:
        return AirSimError(f"camera {self.airsim.camera!r} of vehicle {self.airsim.vehicle!r} is not on the AirSim "
                           f"server at {self.address}: name one of the vehicle's 'Cameras' in settings.json "
                           f"({detail})")

    def _connect(self) -> None:
        """Ping the server, check the vehicle and the camera, read the camera's field of view and pitch."""
        c, a = self._client, self.airsim
        self._call("ping", c.ping)
        try:
            pose = self._call("simGetVehiclePose", c.simGetVehiclePose, a.vehicle)
        except AirSimError as exc:
            raise self._vehicle_error(exc) from None
        if pose.containsNan():
            raise self._vehicle_error(AirSimError("its pose is NaN"))
        try:
            info = self._call("simGetCameraInfo", c.simGetCameraInfo, a.camera, a.vehicle)
        except AirSimError as exc:
            raise self._camera_error(str(exc)) from None
        if not (math.isfinite(info.fov) and 0 < info.fov < 180):
            raise self._camera_error(f"its field of view is {info.fov}")
        q = info.pose.orientation
        pitch, _, _ = quaternion_to_euler(Quaternion(q.w_val, q.x_val, q.y_val, q.z_val))
        self.hfov_deg = float(info.fov)
        self.pitch_deg = round(math.degrees(pitch), 3)  # settings.json gives it in degrees; float32 noise off
        self.intrinsics = CameraIntrinsics.from_fov(self.settings.width, self.settings.height,
                                                    math.radians(self.hfov_deg))
        self._camera = CameraSpec(self.intrinsics, self.hfov_deg, self.pitch_deg)

    # -- set-up ---------------------------------------------------------------------------------
    @property
    def camera(self) -> CameraSpec:
        """The camera's intrinsics (the mission's image size, the server's field of view) and gimbal pitch."""
        return self._camera

    def reset(self, scenario: Scenario) -> Frame:
        """Reset the vehicle, take off, fly to the scenario's start, pause; t = 0 there."""
        c, a = self._client, self.airsim
        self._scenario, self._maps = scenario, None
        slow = a.start_timeout_s  # resetting, taking off and flying to the start take a while
        self._join("reset", self._call("reset", c.client.call_async, "reset"), slow)
        self._call("enableApiControl", c.enableApiControl, True, a.vehicle)
        self._call("armDisarm", c.armDisarm, True, a.vehicle)
        self._call("simPause", c.simPause, False)
        self._join("takeoff", self._call("takeoff", c.takeoffAsync, slow, a.vehicle), slow)
        s = scenario.mission.start
        n, e, d = enu_to_ned(s.x, s.y, s.z)
        yaw_mode = self._module.YawMode(False, math.degrees(enu_yaw_to_ned(s.yaw)))
        self._join("moveToPosition", self._call("moveToPosition", c.moveToPositionAsync, n, e, d, START_SPEED_MPS,
                                                slow, MAX_DOF, yaw_mode, -1, 1, a.vehicle), slow)
        self._call("simPause", c.simPause, True)
        self._move, self._idle = None, True
        self._t, self._frame_index = 0.0, 0
        self._position = self.pose().position
        self._kozs = KOZWatch(scenario.mission.kozs, float(self._position[0]), float(self._position[1]))
        self._collision_stamp = self._collision_info().time_stamp
        return self.frame()

    def _join(self, what: str, future: Any, timeout_s: float) -> Any:
        """The answer of a call made with `call_async`, waited for up to timeout_s (not the usual timeout_s)."""
        _allow(future, timeout_s)
        return self._call(what, future.get, timeout_s=timeout_s)

    # -- control ------------------------------------------------------------------------------
    def command(self, command: Command) -> None:
        """FlyPath: moveOnPath in NED at its speed (facing the way it flies unless a yaw is fixed); Hover: hover.

        `step` reports idle once the command's call has answered (AirSim answers when it is done). `idle` turns
        true during the first call whose reply arrives after that answer: a server that sends the answer after its
        reply to a step's last call makes `idle` a tick late (the loopback test server sends it before its
        `simContinueForTime` reply)."""
        c, a = self._client, self.airsim
        if isinstance(command, FlyPath):
            path = [self._module.Vector3r(*enu_to_ned(*w)) for w in command.waypoints]
            if command.yaw is None:
                drivetrain, yaw_mode = FORWARD_ONLY, self._module.YawMode(False, 0.0)
            else:
                drivetrain, yaw_mode = MAX_DOF, self._module.YawMode(False, math.degrees(enu_yaw_to_ned(command.yaw)))
            self._track(self._call("moveOnPath", c.moveOnPathAsync, path, command.speed_mps, 3e38, drivetrain,
                                   yaw_mode, -1, 1, a.vehicle))
        elif isinstance(command, Hover):
            self._track(self._call("hover", c.hoverAsync, a.vehicle))  # AirSim answers once the vehicle holds still
        else:
            raise TypeError(f"unknown command {command!r}")

    def _track(self, future: Any) -> None:
        """The command's call is pending until the vehicle has done it: not idle until it answers."""
        _allow(future, math.inf)  # a path may fly longer than timeout_s; every other call checks liveness
        self._move, self._idle = future, False
        future.attach_callback(self._answered)

    def _answered(self, future: Any) -> None:
        """The pending command's call answered: the vehicle flew the path, or holds still."""
        if future is self._move:
            self._idle = True

    def _continue(self, seconds: float) -> None:
        """Run the paused simulator for `seconds` and wait until it pauses again."""
        c = self._client
        self._call("simContinueForTime", c.simContinueForTime, seconds)
        is_paused = getattr(c, "simIsPause", None) or c.simIsPaused
        deadline = time.monotonic() + self.airsim.timeout_s
        while not self._call("simIsPaused", is_paused):
            if time.monotonic() > deadline:
                raise AirSimError(f"the AirSim server at {self.address} did not pause {seconds:g} s after "
                                  "simContinueForTime: set \"ClockType\": \"SteppableClock\" in settings.json")
            time.sleep(0.001)

    def _collision_info(self) -> Any:
        return self._call("simGetCollisionInfo", self._client.simGetCollisionInfo, self.airsim.vehicle)

    def step(self, dt: float) -> StepResult:
        """Advance simulated time by dt seconds; KOZ entries/exits and collisions at every sub-step."""
        if self._scenario is None:
            raise RuntimeError("AirSimEnvironment: call reset(scenario) first")
        if not (math.isfinite(dt) and dt >= 0):
            raise ValueError(f"dt must be a finite number >= 0, got {dt}")
        events: list[KOZEvent] = []
        hits: list[Collision] = []
        n = max(1, int(math.ceil(dt / self.airsim.substep_s))) if dt > 0 else 0
        t0 = self._t
        pose = self.pose() if n == 0 else None
        for k in range(n):
            before = self._position
            self._continue(dt / n)
            self._t = t0 + dt * (k + 1) / n
            pose = self.pose()
            p = self._position = pose.position
            assert self._kozs is not None
            events += self._kozs.move(before, p, self._t)
            info = self._collision_info()
            if info.has_collided and info.time_stamp != self._collision_stamp:
                x, y, z = ned_to_enu(info.position.x_val, info.position.y_val, info.position.z_val)
                hits.append(Collision(self._t, x, y, z))
            self._collision_stamp = info.time_stamp
        assert pose is not None
        return StepResult(self._t, pose, tuple(events), tuple(hits), idle=self._idle)

    # -- sensing ------------------------------------------------------------------------------
    @property
    def time_s(self) -> float:
        return self._t

    def pose(self) -> Pose:
        """The vehicle's pose, NED from the server, in ENU."""
        p = self._call("simGetVehiclePose", self._client.simGetVehiclePose, self.airsim.vehicle)
        q = p.orientation
        _, _, yaw = quaternion_to_euler(Quaternion(q.w_val, q.x_val, q.y_val, q.z_val))
        x, y, z = ned_to_enu(p.position.x_val, p.position.y_val, p.position.z_val)
        return Pose(x, y, z, ned_yaw_to_enu(yaw))

    def frame(self) -> Frame:
        """One simGetImages call: Scene, DepthPlanar and (with ground truth) Segmentation, uncompressed."""
        m, a = self._module, self.airsim
        kinds = [SCENE, DEPTH_PLANAR] + ([SEGMENTATION] if self.settings.ground_truth else [])
        requests = [m.ImageRequest(a.camera, kind, kind == DEPTH_PLANAR, False) for kind in kinds]
        responses = self._call("simGetImages", self._client.simGetImages, requests, a.vehicle)
        if len(responses) != len(requests):
            raise self._camera_error(f"simGetImages gave {len(responses)} images for {len(requests)} requests")
        empty = [IMAGE_TYPES[k] for k, r in zip(kinds, responses) if r.width <= 0 or r.height <= 0]
        if empty:
            raise self._camera_error(f"simGetImages sent empty images ({', '.join(empty)})")
        w, h = self.settings.width, self.settings.height
        for kind, r in zip(kinds, responses):
            if (r.width, r.height) != (w, h):
                raise AirSimError(f"camera {a.camera!r} of vehicle {a.vehicle!r} gives {r.width}x{r.height} "
                                  f"{IMAGE_TYPES[kind]} images, the mission asks for {w}x{h}: set the camera's "
                                  f"CaptureSettings (ImageType {kind}) Width/Height in settings.json, or the run's "
                                  "width/height")
        try:
            rgb = decode_bgr(responses[0].image_data_uint8, w, h)
            depth = decode_depth(responses[1].image_data_float, w, h, a.sky_depth_m)
            seg = self._segmentation().ids(decode_bgr(responses[2].image_data_uint8, w, h)) if len(kinds) > 2 else None
        except ImageDecodeError as exc:
            raise AirSimError(f"camera {a.camera!r} of vehicle {a.vehicle!r}: {exc}") from None
        pose = self.pose()
        camera = CameraPose.from_angles(pose.x, pose.y, pose.z, pose.yaw, math.radians(self.pitch_deg))
        frame = Frame(self._frame_index, self._t, rgb, depth, pose, camera, self.intrinsics, seg)
        self._frame_index += 1
        return frame

    def _segmentation(self) -> SegmentationColours:
        if self._seg is None:
            load = getattr(self._module, "load_colormap", None)
            if load is None:
                raise AirSimError("segmentation needs the cosysairsim client (its colormap)")
            self._seg = SegmentationColours(load())
        return self._seg

    def prior_maps(self) -> PriorMaps:
        """Occupancy from the server's voxel grid (`simCreateVoxelGrid`, over the scenario's world, when the server
        runs on this machine, so that its file can be read), else empty; the BEV map is all grass (code 0: AirSim
        has no class map, read it as unknown). Each gap is said in a warning."""
        if self._scenario is None:
            raise RuntimeError("AirSimEnvironment: call reset(scenario) first")
        if self._maps is not None:
            return self._maps
        size = float(self._scenario.world.size_m)
        occupancy, why = self._voxel_occupancy(size)
        if occupancy is None:
            n = int(math.ceil(size))
            occupancy = OccupancyGrid(GridSpec(-size / 2, -size / 2, 1.0, n, n), 0.0, 1.0,
                                      np.zeros((1, n, n), dtype=bool))
            warnings.warn(f"AirSim ({self.address}): no voxel grid ({why}); planning goes around KOZs only and "
                          "collisions are the simulator's; no BEV class map (all grass)", stacklevel=2)
        else:
            warnings.warn(f"AirSim ({self.address}): no BEV class map of the Unreal world (all grass, i.e. unknown)",
                          stacklevel=2)
        g = occupancy.grid
        self._maps = PriorMaps(BEVMap(g, np.zeros((g.ny, g.nx), dtype=np.uint8)), occupancy)
        return self._maps

    def _voxel_occupancy(self, size: float) -> tuple[OccupancyGrid | None, str]:
        """The server's voxel grid over the world, or None and why not."""
        a = self.airsim
        if a.voxel_resolution_m is None:
            return None, "voxel_resolution_m is None"
        if a.host not in ("127.0.0.1", "localhost", "::1"):
            return None, f"the server at {a.host} writes its voxel file on its own machine"
        request = VoxelRequest.covering(-size / 2, -size / 2, size, a.voxel_height_m, a.voxel_resolution_m)
        with tempfile.TemporaryDirectory(prefix="neusis-voxels-") as tmp:
            path = Path(tmp) / "grid.binvox"
            future = self._call("simCreateVoxelGrid", self._client.client.call_async, "simCreateVoxelGrid",
                                self._module.Vector3r(*request.centre_ned), request.size_x, request.size_y,
                                request.size_z, request.res, str(path))
            try:
                written = self._join("simCreateVoxelGrid", future, a.voxel_timeout_s)  # a fine grid takes a while
            except AirSimError as exc:
                if self._gone:
                    raise
                return None, str(exc)
            if not written or not path.is_file():
                return None, "simCreateVoxelGrid wrote no file"
            try:
                return occupancy_from_binvox(path, request), ""
            except ValueError as exc:
                return None, str(exc)

    def close(self) -> None:
        """Release API control (unless the server stopped answering) and the connection."""
        c, a = self._client, self.airsim
        try:
            if self._scenario is not None and not self._gone:
                c.enableApiControl(False, a.vehicle)
        except Exception:  # noqa: BLE001 - closing must not raise: the server may be gone
            pass
        self._scenario, self._gone = None, True
        rpc = getattr(c, "client", None)
        if rpc is not None and hasattr(rpc, "close"):
            rpc.close()


@environment("airsim")
def airsim_environment(settings: EnvironmentSettings) -> AirSimEnvironment:
    """AirSim / Cosys-AirSim as `settings.options` say (`AirSimSettings`: host, port, vehicle, camera, ...; by
    default 127.0.0.1:41451, its first vehicle, camera "0"); an unknown option is refused by name."""
    return AirSimEnvironment(settings, AirSimSettings.model_validate(dict(settings.options)))
