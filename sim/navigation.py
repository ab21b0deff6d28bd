"""A navigation error: the pose the UAV believes (GNSS position and heading) is off its true pose.

A horizontal position bias (x, y) and a heading bias, each a first-order Gauss-Markov process (stationary sd
`position_sd_m` per axis and `heading_sd_deg`, correlation time `correlation_s`), as a consumer GNSS and compass
drift. The error is drawn once per mission on a fixed time grid and read by linear interpolation, so it is a
function of simulated time alone: rewinding the simulator, or rendering ahead, cannot change it.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

#: Spacing (s) of the grid the error is drawn on.
GRID_S = 0.25
#: Seconds the error is drawn for beyond the mission's time limit (it holds its last value after).
MARGIN_S = 60.0


class NavigationErrorConfig(BaseModel):
    """How far the UAV's pose estimate drifts from its true pose (`SimConfig.navigation_error`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    position_sd_m: float = Field(1.5, ge=0, le=100, description="stationary sd of the horizontal bias, per axis (m)")
    heading_sd_deg: float = Field(1.0, ge=0, le=45, description="stationary sd of the heading bias (degrees)")
    correlation_s: float = Field(60.0, gt=0, le=1e5, description="correlation time of both biases (s)")
    seed: int = Field(0, ge=0, description="mixed with the scenario's world seed to draw the error (another draw)")


class NavigationTrack:
    """One mission's error over time: `at(t)` -> (dx, dy, dyaw), true pose + error = believed pose."""

    def __init__(self, config: NavigationErrorConfig, seed: int, duration_s: float) -> None:
        n = int(math.ceil((max(duration_s, 0.0) + MARGIN_S) / GRID_S)) + 1
        rng = np.random.default_rng([seed, config.seed, 0x6E41])
        a = math.exp(-GRID_S / config.correlation_s)
        q = math.sqrt(1.0 - a * a)
        sd = np.array([config.position_sd_m, config.position_sd_m, math.radians(config.heading_sd_deg)])
        draws = rng.standard_normal((n, 3)) * sd
        x = np.empty((n, 3))
        x[0] = draws[0]  # the stationary distribution from the start
        for k in range(1, n):
            x[k] = a * x[k - 1] + q * draws[k]
        x.flags.writeable = False
        self.values: np.ndarray = x
        """(N x 3) the error (m, m, rad) at t = k * GRID_S."""

    def at(self, t: float) -> tuple[float, float, float]:
        """The error (m, m, rad) at simulated time t (clamped to the drawn grid)."""
        f = min(max(t, 0.0) / GRID_S, len(self.values) - 1.0)
        k = min(int(f), len(self.values) - 2)
        w = f - k
        v = self.values[k] * (1.0 - w) + self.values[k + 1] * w
        return float(v[0]), float(v[1]), float(v[2])
