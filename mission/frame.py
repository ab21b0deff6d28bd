"""Sensor data types: UAV pose, camera intrinsics and pose, and the Frame every tool consumes.

The pinhole maths over them (rays, back-projection, projection) lives in `mission.camera`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Pose:
    """The UAV body pose: ENU position (m) and yaw (rad, CCW from +x)."""

    x: float
    y: float
    z: float
    yaw: float

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z], dtype=np.float64)

    def turn_to(self, to: "Pose") -> np.ndarray:
        """The rotation (3 x 3, about the vertical) that takes this pose's heading to `to`'s."""
        c, s = math.cos(to.yaw - self.yaw), math.sin(to.yaw - self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def carry(self, to: "Pose", points: np.ndarray) -> np.ndarray:
        """Points (N x 3) fixed to a body at this pose, moved rigidly with the body to `to`."""
        return to.position + (np.asarray(points, dtype=np.float64) - self.position) @ self.turn_to(to).T


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels; pixel (u, v) has its centre at (u + 0.5, v + 0.5)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_rad: float = math.pi / 2) -> "CameraIntrinsics":
        """Square pixels, principal point at the image centre, horizontal field of view `hfov_rad`."""
        if width < 8 or height < 8:
            raise ValueError(f"camera resolution {width}x{height} is too small (at least 8x8)")
        if not 0.05 < hfov_rad < math.pi - 0.05:
            raise ValueError(f"horizontal field of view {hfov_rad} rad is outside (0.05, pi - 0.05)")
        f = (width / 2) / math.tan(hfov_rad / 2)
        return cls(width, height, f, f, width / 2, height / 2)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)


@dataclass(frozen=True)
class CameraPose:
    """Camera position (ENU m) and rotation camera->world; camera axes: x right, y down, z forward."""

    position: np.ndarray
    rotation: np.ndarray

    def __post_init__(self) -> None:
        for name, shape in (("position", (3,)), ("rotation", (3, 3))):
            a = np.array(getattr(self, name), dtype=np.float64)  # a copy: the caller's array stays the caller's
            if a.shape != shape:
                raise ValueError(f"camera {name} must be {shape}, got {a.shape}")
            a.flags.writeable = False  # a frame's camera is shared by every program and tool that sees it
            object.__setattr__(self, name, a)

    def __reduce__(self) -> tuple[object, ...]:
        return (CameraPose, (self.position, self.rotation))  # unpickled through __post_init__: read-only again

    @classmethod
    def from_angles(cls, x: float, y: float, z: float, yaw: float, pitch: float) -> "CameraPose":
        """A camera at (x, y, z) looking along yaw, tilted by pitch (rad; negative looks down)."""
        cp, sp, cy, sy = math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
        forward = np.array([cp * cy, cp * sy, sp])
        right = np.array([sy, -cy, 0.0])
        down = np.cross(forward, right)
        return cls(np.array([x, y, z], dtype=np.float64), np.stack([right, down, forward], axis=1))

    def world_to_camera(self, points: np.ndarray) -> np.ndarray:
        """ENU points (N x 3) in camera coordinates (N x 3)."""
        return (np.asarray(points, dtype=np.float64) - self.position) @ self.rotation

    def carried(self, body: Pose, to: Pose) -> "CameraPose":
        """This camera, mounted on a body at `body`, moved rigidly with the body to `to` (`Pose.carry`): e.g. a
        frame's estimated camera taken to the UAV's true pose."""
        return CameraPose(body.carry(to, self.position[None])[0], body.turn_to(to) @ self.rotation)


@dataclass(frozen=True)
class Frame:
    """One camera frame: RGB, planar depth and (for oracles and scoring only) instance ids."""

    index: int
    t: float
    rgb: np.ndarray
    depth: np.ndarray
    pose: Pose
    camera: CameraPose
    intrinsics: CameraIntrinsics
    seg: np.ndarray | None = None

    def __post_init__(self) -> None:
        h, w = self.intrinsics.height, self.intrinsics.width
        if self.rgb.shape != (h, w, 3) or self.rgb.dtype != np.uint8:
            raise ValueError(f"rgb must be uint8 {h}x{w}x3, got {self.rgb.dtype} {self.rgb.shape}")
        if self.depth.shape != (h, w) or self.depth.dtype != np.float32:
            raise ValueError(f"depth must be float32 {h}x{w}, got {self.depth.dtype} {self.depth.shape}")
        if self.seg is not None and (self.seg.shape != (h, w) or self.seg.dtype != np.int32):
            raise ValueError(f"seg must be int32 {h}x{w}, got {self.seg.dtype} {self.seg.shape}")
