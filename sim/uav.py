"""UAV kinematics: a point mass with speed, acceleration, climb-rate and yaw-rate limits."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mission.frame import Pose


class UAVLimits(BaseModel):
    """Flight envelope of the simulated UAV."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_speed_mps: float = Field(10.0, gt=0)
    max_accel_mps2: float = Field(3.0, gt=0)
    max_climb_mps: float = Field(3.0, gt=0)
    max_yaw_rate_rps: float = Field(math.radians(90.0), gt=0)
    waypoint_tolerance_m: float = Field(1.0, gt=0)


@dataclass
class UAVState:
    """Position (ENU m), velocity (m/s) and yaw (rad)."""

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0

    def pose(self) -> Pose:
        p = self.position
        return Pose(float(p[0]), float(p[1]), float(p[2]), float(self.yaw))


def _wrap(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


class PointMassUAV:
    """Follows a list of 3D waypoints at a commanded speed, stopping smoothly at the last one."""

    def __init__(self, state: UAVState, limits: UAVLimits) -> None:
        self.state = state
        self.limits = limits
        self.path: list[np.ndarray] = []
        self.speed = limits.max_speed_mps
        self.yaw_target: float | None = None

    def set_path(self, waypoints: list[np.ndarray], speed: float, yaw: float | None = None) -> None:
        """Fly through `waypoints` in order at up to `speed` m/s; `yaw` fixes the heading if given."""
        self.path = [np.asarray(w, dtype=np.float64) for w in waypoints]
        self.speed = float(min(max(speed, 0.0), self.limits.max_speed_mps))
        self.yaw_target = yaw

    @property
    def idle(self) -> bool:
        return not self.path and float(np.linalg.norm(self.state.velocity)) < 0.05

    def step(self, dt: float) -> None:
        """Advance by dt seconds (one Euler step; call with dt <= 0.1 s)."""
        s, lim = self.state, self.limits
        while self.path and np.linalg.norm(self.path[0] - s.position) < lim.waypoint_tolerance_m and len(self.path) > 1:
            self.path.pop(0)
        if self.path:
            target = self.path[0]
            to = target - s.position
            dist = float(np.linalg.norm(to))
            remaining = dist + sum(float(np.linalg.norm(b - a)) for a, b in zip(self.path, self.path[1:]))
            if len(self.path) == 1 and dist < 0.05 and np.linalg.norm(s.velocity) < 0.2:
                self.path.clear()
                desired = np.zeros(3)
            else:
                v = min(self.speed, math.sqrt(2.0 * lim.max_accel_mps2 * max(remaining - 0.02, 0.0)))
                desired = to / max(dist, 1e-9) * v
        else:
            desired = np.zeros(3)
        if abs(desired[2]) > lim.max_climb_mps:
            desired *= lim.max_climb_mps / abs(desired[2])
        dv = desired - s.velocity
        max_dv = lim.max_accel_mps2 * dt
        n = float(np.linalg.norm(dv))
        if n > max_dv:
            dv *= max_dv / n
        s.velocity = s.velocity + dv
        s.position = s.position + s.velocity * dt
        horiz = float(np.hypot(s.velocity[0], s.velocity[1]))
        want = self.yaw_target if self.yaw_target is not None else (
            math.atan2(s.velocity[1], s.velocity[0]) if horiz > 0.5 else s.yaw)
        dyaw = _wrap(want - s.yaw)
        max_dyaw = lim.max_yaw_rate_rps * dt
        s.yaw = _wrap(s.yaw + max(-max_dyaw, min(max_dyaw, dyaw)))
