"""A loopback AirSim server for the tests: real msgpack-rpc (rpc-msgpack's `msgpackrpc.Server`) on 127.0.0.1,
the subset of AirSim's API that `sim.airsim` uses, backed by the built-in simulator.

NED commands become the built-in simulator's `FlyPath` / `Hover`; `simContinueForTime` steps it; frames are
its renders, encoded as AirSim sends uncompressed images (Scene and Segmentation: BGR bytes; DepthPlanar:
float32 values). `hang()` makes it stop answering (every later request waits for ever)."""

from __future__ import annotations

import asyncio
import dataclasses
import math
import threading
import types
from typing import TYPE_CHECKING, Any

import numpy as np

from mission.schema import Scenario
from sim import BuiltinSimulator, FlyPath, Hover, SimConfig
from sim.airsim.frames import enu_to_ned, enu_yaw_to_ned, euler_to_quaternion, ned_to_enu, ned_yaw_to_enu

if TYPE_CHECKING:
    from msgpackrpc.server import AsyncResult

SCENE, DEPTH_PLANAR, SEGMENTATION = 0, 1, 5


def _vector(x: float, y: float, z: float) -> dict[str, float]:
    return {"x_val": float(x), "y_val": float(y), "z_val": float(z)}


def _quaternion(pitch: float, roll: float, yaw: float) -> dict[str, float]:
    q = euler_to_quaternion(pitch, roll, yaw)
    return {"w_val": q.w, "x_val": q.x, "y_val": q.y, "z_val": q.z}


class LoopbackAirSim:
    """The RPC methods (AirSim's names and arguments) over a `BuiltinSimulator` flying `scenario`."""

    def __init__(self, scenario: Scenario, config: SimConfig | None = None, vehicle: str = "Drone1",
                 camera: str = "0") -> None:
        self.scenario = scenario
        self.sim = BuiltinSimulator(config or SimConfig())
        self.vehicle, self.camera = vehicle, camera
        self.paused = False
        self.voxels = True  # serve simCreateVoxelGrid (False: refuse it, as a SimMode without it does)
        self.hanging = False
        self.hang_after_steps: int | None = None  # stop answering after this many simContinueForTime calls
        self.steps = 0
        self._move: Any = None  # the AsyncResult of the pending moveOnPath or hover
        self._collision = {"has_collided": False, "normal": _vector(0, 0, 0), "impact_point": _vector(0, 0, 0),
                           "position": _vector(0, 0, 0), "penetration_depth": 0.0, "time_stamp": 0,
                           "object_name": "", "object_id": -1}
        self._reset_sim()

    def _reset_sim(self) -> None:
        self.sim.reset(self.scenario)
        # reset() rendered frame 0 of the noise sequence: the client's first frame is frame 0 again
        self.sim.restore(dataclasses.replace(self.sim.checkpoint(), frame_index=0))

    def _check_vehicle(self, name: str) -> None:
        if name not in ("", self.vehicle):
            raise ValueError(f"Vehicle API for '{name}' is not available. This could either because this is "
                             "simulation-only API or this vehicle does not exist")

    def _check_camera(self, name: str, vehicle: str) -> None:
        self._check_vehicle(vehicle)
        if str(name) != self.camera:
            raise ValueError(f"Camera '{name}' does not exist on vehicle '{vehicle or self.vehicle}'")

    def _answer_move(self, value: bool) -> None:
        if self._move is not None:
            asyncio.ensure_future(self._move.set_result(value))
            self._move = None

    # -- API ----------------------------------------------------------------------------------
    def ping(self) -> bool:
        return True

    def getServerVersion(self) -> int:
        return 4

    def reset(self) -> None:
        self._answer_move(False)
        self._reset_sim()

    def enableApiControl(self, is_enabled: bool, vehicle_name: str = "") -> None:
        self._check_vehicle(vehicle_name)

    def armDisarm(self, arm: bool, vehicle_name: str = "") -> bool:
        self._check_vehicle(vehicle_name)
        return True

    def simPause(self, is_paused: bool) -> None:
        self.paused = bool(is_paused)

    def simIsPaused(self) -> bool:
        return self.paused

    def simContinueForTime(self, seconds: float) -> AsyncResult | None:
        """Step the simulator; when the pending command is done, its answer goes out before this call's own, so
        that the client has it when this call returns (scheduled apart, a busy server thread could send it after
        the replies to the client's next few calls, and the client's `idle` would come a tick late)."""
        from msgpackrpc.server import AsyncResult

        self.steps += 1
        step = self.sim.step(float(seconds))
        if step.collisions:
            c = step.collisions[-1]
            self._collision.update(has_collided=True, position=_vector(*enu_to_ned(c.x, c.y, c.z)),
                                   time_stamp=int(round(c.t * 1e9)))
        self.paused = True
        if self.hang_after_steps is not None and self.steps >= self.hang_after_steps:
            self.hanging = True
        if not (step.idle and self._move is not None):
            return None
        move, reply = self._move, AsyncResult()
        self._move = None

        async def in_order() -> None:
            await move.set_result(True)
            await reply.set_result(None)

        asyncio.ensure_future(in_order())
        return reply

    def takeoff(self, timeout_sec: float, vehicle_name: str = "") -> bool:
        self._check_vehicle(vehicle_name)
        return True  # the built-in UAV starts in the air, at the mission's start

    def moveToPosition(self, x: float, y: float, z: float, velocity: float, timeout_sec: float, drivetrain: int,
                       yaw_mode: dict[str, Any], lookahead: float, adaptive_lookahead: float,
                       vehicle_name: str = "") -> bool:
        self._check_vehicle(vehicle_name)
        target = np.array(ned_to_enu(x, y, z))
        if np.linalg.norm(target - self.sim.true_pose().position) < 1e-6:
            return True  # already there (the mission start): nothing to fly
        self.sim.command(FlyPath((tuple(target),), float(velocity)))
        for _ in range(int(timeout_sec / 0.05)):
            if self.sim.step(0.05).idle:
                break
        return True

    def moveOnPath(self, path: list[dict[str, float]], velocity: float, timeout_sec: float, drivetrain: int,
                   yaw_mode: dict[str, Any], lookahead: float, adaptive_lookahead: float,
                   vehicle_name: str = "") -> Any:
        from msgpackrpc.server import AsyncResult

        self._check_vehicle(vehicle_name)
        waypoints = tuple(ned_to_enu(p["x_val"], p["y_val"], p["z_val"]) for p in path)
        yaw = None if drivetrain == 1 else ned_yaw_to_enu(math.radians(yaw_mode["yaw_or_rate"]))
        self._answer_move(False)  # a new command cancels the pending one
        self.sim.command(FlyPath(waypoints, float(velocity), yaw))
        self._move = AsyncResult()
        return self._move

    def hover(self, vehicle_name: str = "") -> Any:
        from msgpackrpc.server import AsyncResult

        self._check_vehicle(vehicle_name)
        self._answer_move(False)
        self.sim.command(Hover())
        self._move = AsyncResult()  # answered once the UAV holds still, as AirSim's hover
        return self._move

    def simGetVehiclePose(self, vehicle_name: str = "") -> dict[str, Any]:
        self._check_vehicle(vehicle_name)
        p = self.sim.pose()
        return {"position": _vector(*enu_to_ned(p.x, p.y, p.z)),
                "orientation": _quaternion(0.0, 0.0, enu_yaw_to_ned(p.yaw))}

    def simGetCollisionInfo(self, vehicle_name: str = "") -> dict[str, Any]:
        self._check_vehicle(vehicle_name)
        return dict(self._collision)

    def simGetCameraInfo(self, camera_name: str, vehicle_name: str = "") -> dict[str, Any]:
        self._check_camera(camera_name, vehicle_name)
        p = self.sim.pose()
        pitch = math.radians(self.sim.config.gimbal_pitch_deg)
        return {"pose": {"position": _vector(*enu_to_ned(p.x, p.y, p.z)),
                         "orientation": _quaternion(pitch, 0.0, enu_yaw_to_ned(p.yaw))},
                "fov": float(self.sim.config.hfov_deg), "proj_mat": {"matrix": []}}

    def simCreateVoxelGrid(self, position: dict[str, float], x: int, y: int, z: int, res: float,
                           of: str) -> bool:
        """The built-in world's occupancy sampled at AirSim's voxel centres, written as AirSim writes it."""
        if not self.voxels:
            raise ValueError("simCreateVoxelGrid is not implemented by this SimMode")
        nx, ny, nz = int(x / res), int(y / res), int(z / res)
        i, k, j = np.meshgrid(np.arange(nx), np.arange(nz), np.arange(ny), indexing="ij")  # idx = i + nx(k + nz j)
        north = position["x_val"] + (i - nx // 2) * res
        east = position["y_val"] + (j - ny // 2) * res
        up = -position["z_val"] + (k - nz // 2) * res
        occ = self.sim.prior_maps().occupancy.is_occupied(np.stack([east, north, up], axis=-1).reshape(-1, 3))
        flat = occ.reshape(nx, nz, ny).transpose(2, 1, 0).ravel()  # [i, k, j] -> order of idx (i fastest)
        starts = np.flatnonzero(np.r_[True, flat[1:] != flat[:-1]])
        lengths = np.diff(np.r_[starts, flat.size])
        pairs = []
        for v, n in zip(flat[starts], lengths):
            while n > 0:
                pairs += [int(v), int(min(n, 255))]
                n -= 255
        header = f"#binvox 1\ndim {nx} {nz} {ny}\ntranslate {-x * 0.5} {-y * 0.5} {-z * 0.5}\nscale {1.0 / x}\ndata\n"
        with open(of, "wb") as f:
            f.write(header.encode("ascii") + bytes(pairs))
        return True

    def simGetImages(self, requests: list[dict[str, Any]], vehicle_name: str = "") -> list[dict[str, Any]]:
        self._check_vehicle(vehicle_name)
        frame = self.sim.frame()
        out = []
        for r in requests:
            if str(r["camera_name"]) != self.camera:
                out.append(self._response(r, b"", [], 0, 0))  # AirSim answers an unknown camera with no image
            elif r["image_type"] == SCENE:
                out.append(self._response(r, frame.rgb[:, :, ::-1].tobytes(), [], *frame.rgb.shape[1::-1]))
            elif r["image_type"] == DEPTH_PLANAR:
                out.append(self._response(r, b"", frame.depth.ravel().tolist(), *frame.depth.shape[::-1]))
            elif r["image_type"] == SEGMENTATION:
                from cosysairsim.utils import load_colormap

                bgr = load_colormap()[frame.seg][:, :, ::-1].astype(np.uint8)
                out.append(self._response(r, bgr.tobytes(), [], *frame.seg.shape[::-1]))
            else:
                raise ValueError(f"image type {r['image_type']} is not served by the loopback server")
        return out

    def _response(self, request: dict[str, Any], data: bytes, floats: list[float], width: int,
                  height: int) -> dict[str, Any]:
        p = self.sim.pose()
        return {"image_data_uint8": data, "image_data_float": floats,
                "camera_position": _vector(*enu_to_ned(p.x, p.y, p.z)),
                "camera_orientation": _quaternion(math.radians(self.sim.config.gimbal_pitch_deg), 0.0,
                                                  enu_yaw_to_ned(p.yaw)),
                "time_stamp": int(round(self.sim.time_s * 1e9)), "message": "",
                "pixels_as_float": bool(request["pixels_as_float"]), "compress": False, "width": int(width),
                "height": int(height), "image_type": int(request["image_type"]), "annotation_name": ""}


class _Dispatcher:
    """What the msgpackrpc server calls: the backend's methods, or (hanging) a reply that never comes."""

    def __init__(self, backend: LoopbackAirSim) -> None:
        self._backend = backend

    def __getattr__(self, name: str) -> Any:
        from msgpackrpc.server import AsyncResult

        b = self._backend
        if name.startswith("_") or not hasattr(b, name) or not callable(getattr(b, name)):
            raise AttributeError(name)
        if b.hanging:
            return lambda *args: AsyncResult()
        return getattr(b, name)


class LoopbackServer:
    """`backend` served on 127.0.0.1 at a free port, in a background thread; a context manager."""

    def __init__(self, backend: LoopbackAirSim) -> None:
        self.backend = backend
        self.port = 0
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._ioloop: Any = None
        self._thread = threading.Thread(target=self._serve, name="airsim-loopback", daemon=True)

    def _serve(self) -> None:
        import msgpackrpc
        from msgpackrpc.transport import tcp
        from tornado import netutil

        class Transport(tcp.ServerTransport):
            def listen(self, server: Any) -> None:  # on loopback only, at a free port
                self._server = server
                self._mp_server = tcp.MessagePackServer(self)
                sockets = netutil.bind_sockets(0, "127.0.0.1")
                self._mp_server.add_sockets(sockets)
                self.port = sockets[0].getsockname()[1]

        try:
            asyncio.set_event_loop(asyncio.new_event_loop())
            loop = msgpackrpc.Loop()
            server = msgpackrpc.Server(_Dispatcher(self.backend), loop=loop,
                                       builder=types.SimpleNamespace(ServerTransport=Transport))
            server.listen(msgpackrpc.Address("127.0.0.1", 0))
            self.port = server._listeners[0].port
            self._ioloop = loop._ioloop
        except BaseException as exc:  # noqa: BLE001 - reported by start()
            self._error = exc
            self._ready.set()
            return
        self._ready.set()
        try:
            loop.start()
        finally:
            server.close()
            self._ioloop.close(all_fds=True)

    def start(self) -> "LoopbackServer":
        self._thread.start()
        self._ready.wait(10)
        if self._error is not None:
            raise self._error
        return self

    def stop(self) -> None:
        """Stop serving and close every connection."""
        if self._ioloop is not None and self._thread.is_alive():
            self._ioloop.add_callback(self._ioloop.stop)
        self._thread.join(10)
        self.backend.sim.close()

    def __enter__(self) -> "LoopbackServer":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
