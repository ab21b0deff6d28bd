"""Scripted camera flights: the mission's lawnmower stages, sampled every 20 m, and the frames rendered along them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon

from mission import GeneratorRequest, generate_scenario
from neusis import flights
from sim import BuiltinSimulator, SimConfig
from snac import BoustrophedonCoverage, Navigator


def test_select_frames_gives_even_windows_of_consecutive_frames() -> None:
    w = flights.select_frames(100, 30, 10)
    assert [len(x) for x in w] == [10, 10, 10] and w[0][0] == 0 and w[-1][-1] == 99
    assert all(b - a == 1 for x in w for a, b in zip(x, x[1:]))
    assert sorted(set(i for x in w for i in x)) == [i for x in w for i in x]  # no overlap
    assert flights.select_frames(5, 30, 10) == [[0, 1, 2, 3, 4]]
    assert [len(x) for x in flights.select_frames(100, 25, 10)] == [10, 10, 5]
    assert flights.select_frames(57, 3, 10) == [[27, 28, 29]]


@pytest.mark.parametrize("seed", [50000, 50001, 50002])
def test_flights_fly_the_mission_altitude_every_20_m_over_every_aoi_around_the_kozs(seed: int) -> None:
    scenario = generate_scenario(GeneratorRequest(seed=seed))
    m = scenario.mission
    poses = flights.flight_poses(scenario)
    pos = np.array([p.position for p in poses])
    assert np.allclose(pos[:, 2], m.altitude_m)
    assert np.allclose(pos[0, :2], (m.start.x, m.start.y))
    steps = np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1)
    assert steps.max() <= flights.STEP_M + 1e-6 and np.median(steps) == pytest.approx(flights.STEP_M)
    fwd = poses[0].rotation[:, 2]
    assert math.degrees(math.asin(fwd[2])) == pytest.approx(-50.0)
    path = flights.flight_path(scenario)
    line = LineString(path)
    for k in m.kozs:  # the flight keeps the mission's KOZ margin
        assert Polygon(k.polygon).distance(line) >= flights.KOZ_MARGIN_M - 1e-3
    nav = Navigator([k.polygon for k in m.kozs], margin_m=flights.KOZ_MARGIN_M)
    cover = BoustrophedonCoverage(m, nav, flights.LANE_SPACING_M)
    for aoi in m.aois:  # every lane end of the AOI's sweep is on the flight, AOIs in the listed order
        sweep = cover.sweep(aoi.id, tuple(path[0]))
        assert sweep and min(float(np.linalg.norm(path - np.array(p), axis=1).min()) for p in sweep) < 1e-6
    from shapely.geometry import Point

    firsts = [next(i for i, p in enumerate(path) if Polygon(a.polygon).buffer(1e-6).covers(Point(p))) for a in m.aois]
    assert firsts == sorted(firsts)


def test_camera_frames_are_stamped_and_rendered_without_flying() -> None:
    scenario = generate_scenario(GeneratorRequest(seed=50000))
    sim = BuiltinSimulator(SimConfig(width=64, height=48))
    sim.reset(scenario)
    poses = flights.flight_poses(scenario)[:3]
    frames = list(flights.camera_frames(sim, poses, 0.5))
    again = list(flights.camera_frames(sim, poses))
    sim.close()
    assert [(f.index, f.t) for f in frames] == [(0, 0.0), (1, 0.5), (2, 1.0)]
    assert [f.index for f in again] == [4, 5, 6] and all(f.t == 0.0 for f in again)  # the simulator's own counter
    assert all(np.allclose(f.camera.position, p.position) for f, p in zip(frames, poses))
