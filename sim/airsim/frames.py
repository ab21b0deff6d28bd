"""ENU <-> NED at the AirSim boundary: positions, yaw, and the quaternions AirSim's poses carry.

ENU: x east, y north, z up, yaw CCW from +x (east). NED: x north, y east, z down, yaw clockwise from
north. Euler angles follow AirSim's `to_quaternion(pitch, roll, yaw)` / `to_eularian_angles`."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Quaternion:
    """A unit quaternion (w, x, y, z) as AirSim's `Quaternionr` holds it."""

    w: float
    x: float
    y: float
    z: float


def enu_to_ned(x: float, y: float, z: float) -> tuple[float, float, float]:
    """ENU (east, north, up) metres as NED (north, east, down)."""
    return (float(y), float(x), -float(z))


def ned_to_enu(n: float, e: float, d: float) -> tuple[float, float, float]:
    """NED (north, east, down) metres as ENU (east, north, up)."""
    return (float(e), float(n), -float(d))


def wrap_angle(a: float) -> float:
    """The angle in [-pi, pi]."""
    return math.remainder(a, 2 * math.pi)


def enu_yaw_to_ned(yaw: float) -> float:
    """ENU yaw (CCW from east) as NED yaw (clockwise from north), both in radians."""
    return wrap_angle(math.pi / 2 - yaw)


def ned_yaw_to_enu(yaw: float) -> float:
    """NED yaw (clockwise from north) as ENU yaw (CCW from east), both in radians."""
    return wrap_angle(math.pi / 2 - yaw)


def euler_to_quaternion(pitch: float, roll: float, yaw: float) -> Quaternion:
    """NED Euler angles (rad) as a quaternion (AirSim's `to_quaternion`)."""
    t0, t1 = math.cos(yaw * 0.5), math.sin(yaw * 0.5)
    t2, t3 = math.cos(roll * 0.5), math.sin(roll * 0.5)
    t4, t5 = math.cos(pitch * 0.5), math.sin(pitch * 0.5)
    return Quaternion(w=t0 * t2 * t4 + t1 * t3 * t5, x=t0 * t3 * t4 - t1 * t2 * t5,
                      y=t0 * t2 * t5 + t1 * t3 * t4, z=t1 * t2 * t4 - t0 * t3 * t5)


def quaternion_to_euler(q: Quaternion) -> tuple[float, float, float]:
    """(pitch, roll, yaw) in radians of a NED quaternion (AirSim's `to_eularian_angles`)."""
    ysqr = q.y * q.y
    roll = math.atan2(2.0 * (q.w * q.x + q.y * q.z), 1.0 - 2.0 * (q.x * q.x + ysqr))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (q.w * q.y - q.z * q.x))))
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (ysqr + q.z * q.z))
    return pitch, roll, yaw
