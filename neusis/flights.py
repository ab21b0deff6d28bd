"""Scripted camera flights for the evaluations, the training data and the benchmarks.

A flight is the mission's own lawnmower, built from the planner's stages (`snac`): the AOIs in the
scenario's order (`ListedOrder`), each swept by the boustrophedon coverage with lanes `spacing_m`
apart, joined by the navigator around the KOZs, from the start at the mission altitude. Camera
poses are sampled every `step_m` metres along it, facing the way flown, at the gimbal's pitch, and
rendered without flying there (`sim.CameraViews`): frame loops that need no planner and no clock
still see the frames a mission would.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence

import numpy as np

from mission.frame import CameraPose, Frame
from mission.schema import Scenario
from sim import CameraViews, SimConfig
from snac import BoustrophedonCoverage, ListedOrder, Navigator, StagedPlanner, prior_state

#: Flight speed of the scripted flights (m/s) and the default distance between frames (2 s of flight).
SPEED_MPS = 10.0
FRAME_INTERVAL_S = 2.0
STEP_M = SPEED_MPS * FRAME_INTERVAL_S
#: The mission camera's period (s): 2 frames per simulated second, as `LoopSettings.camera_hz`.
MISSION_FRAME_DT_S = 0.5
#: Distance between the lanes over an AOI (the camera sees ~75 m across at its centre).
LANE_SPACING_M = 40.0
#: KOZ margin of the flights' navigator (as a mission's).
KOZ_MARGIN_M = 5.0


def flight_path(scenario: Scenario, spacing_m: float = LANE_SPACING_M) -> np.ndarray:
    """Waypoints (N x 2): the start, then every AOI in order, swept by a lawnmower, joined around the KOZs."""
    m = scenario.mission
    nav = Navigator.for_mission(m, margin_m=KOZ_MARGIN_M)
    planner = StagedPlanner(ListedOrder(m), BoustrophedonCoverage(m, nav, spacing_m), nav)
    start = (float(m.start.x), float(m.start.y))
    plan = planner.plan(prior_state(m, nav, start, SPEED_MPS, scenario.world.size_m / 2))
    pts = [np.array(start, dtype=np.float64)] + [np.array(w[:2], dtype=np.float64) for w in plan.waypoints]
    out = [pts[0]]
    for p in pts[1:]:
        if np.linalg.norm(p - out[-1]) > 1e-6:
            out.append(p)
    return np.array(out)


def flight_poses(scenario: Scenario, step_m: float = STEP_M, pitch_rad: float | None = None,
                 spacing_m: float = LANE_SPACING_M) -> list[CameraPose]:
    """Camera poses every `step_m` metres along `flight_path`, at the mission altitude, facing the way flown."""
    pitch = math.radians(SimConfig().gimbal_pitch_deg) if pitch_rad is None else pitch_rad
    pts = flight_path(scenario, spacing_m)
    z = scenario.mission.altitude_m
    if len(pts) < 2:
        return [CameraPose.from_angles(float(pts[0][0]), float(pts[0][1]), z, scenario.mission.start.yaw, pitch)]
    seg = np.cumsum([0.0] + [float(np.linalg.norm(b - a)) for a, b in zip(pts, pts[1:])])
    poses = []
    for s in np.arange(0.0, seg[-1] + 1e-9, step_m):
        i = min(int(np.searchsorted(seg, s, side="right")) - 1, len(pts) - 2)
        f = (s - seg[i]) / max(seg[i + 1] - seg[i], 1e-9)
        p = pts[i] + f * (pts[i + 1] - pts[i])
        d = pts[i + 1] - pts[i]
        poses.append(CameraPose.from_angles(float(p[0]), float(p[1]), z, math.atan2(d[1], d[0]), pitch))
    return poses


def select_frames(n_total: int, n: int, window: int) -> list[list[int]]:
    """Windows of consecutive pose indices, n in all, spread evenly over the n_total poses."""
    if n >= n_total:
        return [list(range(n_total))] if n_total else []
    window = max(1, window)
    sizes = [window] * (n // window) + ([n % window] if n % window else [])
    free = n_total - n
    k = len(sizes)
    out, used = [], 0
    for i, size in enumerate(sizes):
        start = used + (round(free * i / (k - 1)) if k > 1 else free // 2)
        out.append(list(range(start, start + size)))
        used += size
    return out


def camera_frames(env: CameraViews, poses: Sequence[CameraPose], dt_s: float | None = None) -> Iterator[Frame]:
    """One frame per pose, rendered without flying there; stamped index i and time i * dt_s when dt_s is given."""
    for i, pose in enumerate(poses):
        yield env.render(pose) if dt_s is None else env.render(pose, t=i * dt_s, index=i)


def mission_camera_poses(scenario: Scenario, frames: int | None = None) -> list[CameraPose]:
    """The flight as the mission camera sees it: a pose every 0.5 s at 10 m/s, until the time limit (or `frames`)."""
    poses = flight_poses(scenario, step_m=SPEED_MPS * MISSION_FRAME_DT_S)
    limit = int(scenario.mission.time_limit_s / MISSION_FRAME_DT_S)
    return poses[: min(limit, frames or limit)]
