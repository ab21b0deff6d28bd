"""The camera's ground footprint: which flat-ground points a pinhole camera at altitude h, pitched below the
horizon, sees well from a UAV position and heading (the coverage planner's sensor model).

For a ground point at forward distance f and lateral offset l (metres, in the UAV's heading frame) the
camera, pitched p below the horizon, has planar depth z = f cos p + h sin p, image offsets
x = l / z and y = (h cos p - f sin p) / z. The point is seen when z > 0, |x| <= tan(hfov / 2),
|y| <= tan(vfov / 2), its range sqrt(f^2 + l^2 + h^2) <= `max_range_m` and its ground distance
sqrt(f^2 + l^2) <= `max_ground_m` and its planar depth z <= `max_depth_m` (each when set): the same limits
the world model's coverage map applies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Footprint:
    """Flat-ground footprint of a camera at `altitude_m`, pitched `pitch_deg` (< 0: below the horizon)."""

    altitude_m: float
    pitch_deg: float
    tan_half_h: float
    tan_half_v: float
    max_range_m: float
    max_ground_m: float | None = None
    max_depth_m: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.altitude_m) and self.altitude_m > 0):
            raise ValueError(f"altitude_m: expected a finite number > 0, got {self.altitude_m!r}")
        if not (math.isfinite(self.pitch_deg) and -90 <= self.pitch_deg < 0):
            raise ValueError(f"pitch_deg: expected a number in [-90, 0), got {self.pitch_deg!r}")
        for name in ("tan_half_h", "tan_half_v", "max_range_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a finite number > 0, got {v!r}")
        for name in ("max_ground_m", "max_depth_m"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a finite number > 0 or None, got {v!r}")

    @classmethod
    def of_camera(cls, altitude_m: float, width_px: int, height_px: int, fx: float, fy: float, pitch_deg: float,
                  max_range_m: float, max_ground_m: float | None = None,
                  max_depth_m: float | None = None) -> "Footprint":
        """The footprint of a pinhole camera (image size and focal lengths in pixels)."""
        return cls(float(altitude_m), float(pitch_deg), width_px / 2 / fx, height_px / 2 / fy, float(max_range_m),
                   None if max_ground_m is None else float(max_ground_m),
                   None if max_depth_m is None else float(max_depth_m))

    def sees_local(self, forward: np.ndarray, lateral: np.ndarray) -> np.ndarray:
        """Whether ground points at (forward, lateral) metres from the UAV, in its heading frame, are seen."""
        f = np.asarray(forward, dtype=np.float64)
        lat = np.asarray(lateral, dtype=np.float64)
        h, p = self.altitude_m, math.radians(-self.pitch_deg)
        z = f * math.cos(p) + h * math.sin(p)
        safe = np.where(z > 1e-9, z, 1.0)
        ok = (z > 1e-9) & (np.abs(lat) <= self.tan_half_h * safe) & \
            (np.abs(h * math.cos(p) - f * math.sin(p)) <= self.tan_half_v * safe)
        ground2 = f * f + lat * lat
        ok &= ground2 + h * h <= self.max_range_m ** 2
        if self.max_ground_m is not None:
            ok &= ground2 <= self.max_ground_m ** 2
        if self.max_depth_m is not None:
            ok &= z <= self.max_depth_m
        return ok

    def sees(self, position: tuple[float, float], heading_rad: float, points: np.ndarray) -> np.ndarray:
        """Whether the ground points (N x 2, ENU) are seen from `position` facing `heading_rad`."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        d = pts - np.asarray(position, dtype=np.float64)
        c, s = math.cos(heading_rad), math.sin(heading_rad)
        return self.sees_local(d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c)

    def seen_along(self, a: tuple[float, float], b: tuple[float, float], points: np.ndarray,
                   step_m: float = 5.0) -> np.ndarray:
        """Whether the ground points are seen at some pose every `step_m` metres along the leg a -> b, facing b."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        length = math.dist(a, b)
        out = np.zeros(len(pts), dtype=bool)
        if length < 1e-9 or not len(pts):
            return out
        heading = math.atan2(b[1] - a[1], b[0] - a[0])
        for s in np.linspace(0.0, length, max(2, int(math.ceil(length / step_m)) + 1)):
            f = s / length
            out |= self.sees((a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])), heading, pts)
        return out

    @property
    def ground_reach_m(self) -> float:
        """An upper bound on the ground distance of any point seen (the range and ground limits)."""
        reach = math.sqrt(max(self.max_range_m ** 2 - self.altitude_m ** 2, 0.0))
        return reach if self.max_ground_m is None else min(reach, self.max_ground_m)

    def swath_m(self, samples: int = 400) -> float:
        """The width of ground a straight flight sees: twice the widest lateral reach over the footprint's depth."""
        reach = self.ground_reach_m
        if reach <= 0:
            return 0.0
        f = np.linspace(0.0, reach, samples)
        lo, hi = np.zeros(samples), np.full(samples, reach)
        for _ in range(40):  # bisection on the lateral reach at each forward distance
            mid = (lo + hi) / 2
            ok = self.sees_local(f, mid)
            lo = np.where(ok, mid, lo)
            hi = np.where(ok, hi, mid)
        seen_at_all = self.sees_local(f, np.zeros(samples))
        return float(2.0 * np.max(np.where(seen_at_all, lo, 0.0)))
