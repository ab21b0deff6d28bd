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
    waypoint_tolerance_m: float = Field(0.5, gt=0)
    corner_error_m: float = Field(1.0, gt=0, description="largest overshoot allowed at a path corner")


@dataclass
class UAVState:
    """Position (ENU m), velocity (m/s) and yaw (rad)."""

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0

    def pose(self) -> Pose:
        p = self.position
        return Pose(float(p[0]), float(p[1]), float(p[2]), float(self.yaw))


_CROSS_TRACK_GAIN = 1.0  # 1/s: cross-track error (m) -> corrective velocity (m/s)
_SHARE = 0.8  # share of the acceleration for the first need (braking, else cross-track), the rest for the other


def _wrap(a: float) -> float:
    return math.remainder(a, 2 * math.pi)


class PointMassUAV:
    """Follows 3D waypoints in order at a commanded speed, slowing for corners and stopping at the end.

    The speed allowed at each waypoint keeps the overshoot of a turn by angle theta within
    `corner_error_m` (v <= sqrt(e * a' / 2) / sin(theta / 2)), and a backward pass makes every
    waypoint's speed reachable by braking from the one before it, at a' = 0.8 of the acceleration
    limit. Each step spends that share on the first need (braking to the profile, else steering
    back onto the segment) and the rest on the other; a waypoint is passed when the UAV is within
    `waypoint_tolerance_m` of it or beyond its end of the segment.
    """

    def __init__(self, state: UAVState, limits: UAVLimits) -> None:
        self.state = state
        self.limits = limits
        self.path: list[np.ndarray] = []
        self._corner_speed: list[float] = []
        self._segment_start = state.position.copy()
        self.speed = limits.max_speed_mps
        self.yaw_target: float | None = None

    def set_path(self, waypoints: list[np.ndarray], speed: float, yaw: float | None = None) -> None:
        """Fly through `waypoints` in order at up to `speed` m/s; `yaw` fixes the heading if given."""
        self.path = []
        for w in waypoints:  # repeated waypoints would hide the turn they make
            p = np.asarray(w, dtype=np.float64)
            if not self.path or float(np.linalg.norm(p - self.path[-1])) > 1e-3:
                self.path.append(p)
        self._segment_start = self.state.position.copy()
        self.speed = float(min(max(speed, 0.0), self.limits.max_speed_mps))
        self.yaw_target = yaw
        self._corner_speed = self._plan_speeds()

    def _plan_speeds(self) -> list[float]:
        lim = self.limits
        if not self.path:
            return []
        pts = [self.state.position.copy()] + self.path  # the turn at the first waypoint counts too
        v = [self.speed] * len(pts)
        v[-1] = 0.0
        for i in range(1, len(pts) - 1):
            a, b = pts[i] - pts[i - 1], pts[i + 1] - pts[i]
            na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
            if na < 1e-9 or nb < 1e-9:
                continue
            theta = math.acos(max(-1.0, min(1.0, float(a @ b) / (na * nb))))
            half = math.sin(theta / 2)
            if half > 1e-6:
                v[i] = min(v[i], math.sqrt(0.5 * lim.corner_error_m * _SHARE * lim.max_accel_mps2) / half)
        for i in range(len(pts) - 2, -1, -1):  # each speed must be reachable by braking from the one before
            seg = float(np.linalg.norm(pts[i + 1] - pts[i]))
            v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2 * _SHARE * lim.max_accel_mps2 * seg))
        return v[1:]

    @property
    def idle(self) -> bool:
        return not self.path and float(np.linalg.norm(self.state.velocity)) < 0.05

    def step(self, dt: float) -> None:
        """Advance by dt seconds (one Euler step; call with dt <= 0.1 s)."""
        s, lim = self.state, self.limits
        while len(self.path) > 1:  # passed (or reached) the current waypoint: on to the next segment
            seg = self.path[0] - self._segment_start
            passed = float((s.position - self._segment_start) @ seg) >= float(seg @ seg)
            if not (passed or np.linalg.norm(self.path[0] - s.position) < lim.waypoint_tolerance_m):
                break
            self._segment_start = self.path.pop(0)
            self._corner_speed.pop(0)
        desired = np.zeros(3)
        axis: np.ndarray | None = None
        if self.path:
            to = self.path[0] - s.position
            dist = float(np.linalg.norm(to))
            if len(self.path) == 1 and dist < 0.05 and np.linalg.norm(s.velocity) < 0.2:
                self.path.clear()
                self._corner_speed.clear()
            else:
                v_end = self._corner_speed[0]
                seg = self.path[0] - self._segment_start
                if float(np.linalg.norm(seg)) > 1e-6:
                    axis = seg / np.linalg.norm(seg)
                    ahead = float(to @ axis)  # signed: negative once past the waypoint
                    v = min(self.speed, math.sqrt(v_end ** 2 + 2.0 * _SHARE * lim.max_accel_mps2
                                                  * max(abs(ahead) - 0.02, 0.0)))
                    cross = -(to - ahead * axis)  # steer back onto the segment
                    desired = axis * math.copysign(v, ahead) - _CROSS_TRACK_GAIN * cross
                else:
                    v = min(self.speed, math.sqrt(v_end ** 2 + 2.0 * _SHARE * lim.max_accel_mps2
                                                  * max(dist - 0.02, 0.0)))
                    desired = to / max(dist, 1e-9) * v
        n_des = float(np.linalg.norm(desired))
        if n_des > self.speed:  # the cross-track term must not push the speed over the limit
            desired *= self.speed / n_des
        if abs(desired[2]) > lim.max_climb_mps:
            desired *= lim.max_climb_mps / abs(desired[2])
        dv = desired - s.velocity
        budget = lim.max_accel_mps2 * dt
        if axis is not None:
            along = (dv @ axis) * axis
            perp = dv - along
            braking = float(dv @ axis) < 0.0 and float(s.velocity @ axis) > 0.0
            first, second = (along, perp) if braking else (perp, along)  # braking to the profile comes first
            n_first = float(np.linalg.norm(first))
            if n_first > _SHARE * budget:
                first = first * (_SHARE * budget / n_first)
            rest = math.sqrt(max(budget ** 2 - float(first @ first), 0.0))
            n_second = float(np.linalg.norm(second))
            if n_second > rest:
                second = second * (rest / n_second)
            dv = first + second
        elif float(np.linalg.norm(dv)) > budget:
            dv *= budget / float(np.linalg.norm(dv))
        s.velocity = s.velocity + dv
        s.position = s.position + s.velocity * dt
        horiz = float(np.hypot(s.velocity[0], s.velocity[1]))
        want = self.yaw_target if self.yaw_target is not None else (
            math.atan2(s.velocity[1], s.velocity[0]) if horiz > 0.5 else s.yaw)
        dyaw = _wrap(want - s.yaw)
        max_dyaw = lim.max_yaw_rate_rps * dt
        s.yaw = _wrap(s.yaw + max(-max_dyaw, min(max_dyaw, dyaw)))
