"""The simulator's navigation error (`SimConfig.navigation_error`): the agent's poses and frames carry the UAV's
estimate, the pictures and the referee the truth, and the error is a function of simulated time."""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission import parse_scenario
from mission.frame import CameraPose, Frame
from mission.generator import GeneratorRequest, generate_scenario
from mission.schema import Scenario
from sim import BuiltinSimulator, FlyPath, NavigationErrorConfig, NavigationTrack, SimConfig
from sim.navigation import GRID_S

SMALL = dict(width=64, height=48, shadow_resolution_m=2.0)
ERROR = NavigationErrorConfig(position_sd_m=2.0, heading_sd_deg=2.0, correlation_s=30.0)


@pytest.fixture(scope="module")
def scenario():
    return generate_scenario(GeneratorRequest(seed=50002))


def _flown(config: SimConfig, scenario: Scenario, seconds: float = 6.0,
           yaw: float | None = None) -> tuple[BuiltinSimulator, list[Frame], list]:
    """Reset, fly a 40 m leg east of the estimated start, and return the simulator, every frame (one per 0.5 s)
    and every step's KOZ events on the way."""
    sim = BuiltinSimulator(config)
    frames = [sim.reset(scenario)]
    p = sim.pose()
    sim.command(FlyPath(((p.x + 40.0, p.y, p.z),), 8.0, yaw))
    events = []
    for _ in range(int(seconds / 0.5)):
        events += sim.step(0.5).koz_events
        frames.append(sim.frame())
    return sim, frames, events


@contextmanager
def _drifting(scenario: Scenario) -> Iterator[BuiltinSimulator]:
    """A simulator with `ERROR`, reset to `scenario`, closed afterwards."""
    sim = BuiltinSimulator(SimConfig(**SMALL, navigation_error=ERROR))
    try:
        sim.reset(scenario)
        yield sim
    finally:
        sim.close()


def _turned(a: float, b: float) -> float:
    """a - b as an angle in (-pi, pi]."""
    return math.remainder(a - b, 2 * math.pi)


def test_the_frames_are_seen_from_the_truth_and_stamped_with_the_estimate(scenario) -> None:
    exact, ref, _ = _flown(SimConfig(**SMALL), scenario)
    drifting, got, _ = _flown(SimConfig(**SMALL, navigation_error=ERROR), scenario)
    try:
        track = NavigationTrack(ERROR, scenario.world.seed, scenario.mission.time_limit_s)
        dx, dy, dyaw = track.at(0.0)
        # the first frame: the same true pose, so the same pixels, but another stamped pose
        assert np.array_equal(ref[0].rgb, got[0].rgb) and np.array_equal(ref[0].depth, got[0].depth)
        assert got[0].pose.x == pytest.approx(ref[0].pose.x + dx) and got[0].pose.y == pytest.approx(ref[0].pose.y + dy)
        assert _turned(got[0].pose.yaw, ref[0].pose.yaw) == pytest.approx(dyaw)
        assert math.hypot(dx, dy) > 0.1
        # later: the stamp is the true pose plus the error at its time, and the stamped camera stands there too
        true, ex, ey = drifting.true_pose(), *track.at(got[-1].t)[:2]
        assert got[-1].pose.x == pytest.approx(true.x + ex) and got[-1].pose.y == pytest.approx(true.y + ey)
        assert np.allclose(got[-1].camera.position, got[-1].pose.position)
        looks = got[-1].camera.rotation[:, 2]  # the stamped camera looks along the estimated yaw
        assert math.atan2(looks[1], looks[0]) == pytest.approx(got[-1].pose.yaw)
        # the leg was commanded relative to the estimate at the command, so it is truly the exact simulator's leg:
        # every picture is the same, every stamp is off
        assert all(np.array_equal(a.rgb, b.rgb) for a, b in zip(ref, got))
        assert all(a.pose != b.pose for a, b in zip(ref, got))
    finally:
        exact.close()
        drifting.close()


def test_a_path_is_flown_by_the_estimate(scenario) -> None:
    with _drifting(scenario) as sim:
        track = NavigationTrack(ERROR, scenario.world.seed, scenario.mission.time_limit_s)
        p = sim.pose()
        goal = (p.x + 30.0, p.y + 10.0, p.z)
        sim.command(FlyPath((goal,), 8.0))
        bx, by, _ = track.at(sim.time_s)  # the error the goal is flown by
        for _ in range(40):
            if sim.step(0.5).idle:
                break
        assert sim.step(0.0).idle
        believed, true = sim.pose(), sim.true_pose()
        dx, dy, _ = track.at(sim.time_s)
        assert math.hypot(believed.x - true.x - dx, believed.y - true.y - dy) < 1e-9
        # it truly stands where it believed the goal to be when commanded (off the goal by that error)
        assert math.hypot(true.x + bx - goal[0], true.y + by - goal[1]) < 0.05
        assert math.hypot(true.x - goal[0], true.y - goal[1]) > 0.1


def test_rewinding_replays_the_same_estimates(scenario) -> None:
    with _drifting(scenario) as sim:
        p = sim.pose()
        sim.command(FlyPath(((p.x + 40.0, p.y, p.z),), 8.0))
        sim.step(1.0)
        mark = sim.checkpoint()
        first = [(sim.step(0.5).pose, sim.frame().camera.position.copy()) for _ in range(4)]
        sim.restore(mark)
        again = [(sim.step(0.5).pose, sim.frame().camera.position.copy()) for _ in range(4)]
        assert [a for a, _ in first] == [a for a, _ in again]
        assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(first, again))


def test_without_an_error_the_estimate_is_the_truth(scenario) -> None:
    sim, frames, _ = _flown(SimConfig(**SMALL), scenario, seconds=2.0)
    try:
        assert sim.pose() == sim.true_pose() and frames[-1].pose == sim.true_pose()
        assert sim.step(0.5).true_pose is None  # nothing better to tell the scorer
    finally:
        sim.close()


def test_steps_tell_the_scorer_the_true_pose_and_the_camera_carried_there_is_the_true_one(scenario) -> None:
    with _drifting(scenario) as sim:
        step = sim.step(0.5)
        frame = sim.frame()
        assert step.true_pose == sim.true_pose() and step.pose == frame.pose != step.true_pose
        true = CameraPose.from_angles(step.true_pose.x, step.true_pose.y, step.true_pose.z, step.true_pose.yaw,
                                      math.radians(sim.config.gimbal_pitch_deg))
        carried = frame.camera.carried(step.pose, step.true_pose)
        assert np.allclose(carried.position, true.position) and np.allclose(carried.rotation, true.rotation)


def test_the_referee_and_a_fixed_yaw_see_the_truth() -> None:
    """The same true leg flown with and without the error (it is commanded relative to the estimate) across a
    KOZ: the same KOZ events; a fixed yaw is held as the UAV believed it at the command, truly off by that error."""
    s = parse_scenario(data={
        "format": "neusis-scenario/1",
        "mission": {"start": {"x": 0.0, "y": 0.0, "z": 20.0, "yaw": 0.0},
                    "eois": [{"id": "eoi1", "description": "a red SUV"}],
                    "aois": [{"id": "aoi1", "polygon": [[-60.0, -60.0], [60.0, -60.0], [60.0, 60.0], [-60.0, 60.0]]}],
                    "kozs": [{"id": "k1", "polygon": [[15.0, -8.0], [25.0, -8.0], [25.0, 8.0], [15.0, 8.0]]}]},
        "world": {"seed": 7, "size_m": 200.0, "generate": False, "cars": []}})
    exact, ref, ref_events = _flown(SimConfig(**SMALL), s, yaw=0.3)
    drifting, got, got_events = _flown(SimConfig(**SMALL, navigation_error=ERROR), s, yaw=0.3)
    try:
        assert [e.entered for e in ref_events] == [True, False] and ref_events == got_events
        assert not np.array_equal(ref[-1].rgb, got[-1].rgb)  # the same path, truly facing another way
        track = NavigationTrack(ERROR, s.world.seed, s.mission.time_limit_s)
        assert _turned(drifting.pose().yaw, 0.3) == pytest.approx(track.at(drifting.time_s)[2] - track.at(0.0)[2],
                                                                  abs=1e-6)
        assert _turned(drifting.true_pose().yaw, 0.3) == pytest.approx(-track.at(0.0)[2], abs=1e-6)
    finally:
        exact.close()
        drifting.close()


@settings(max_examples=25, deadline=None)
@given(st.floats(0.1, 5.0), st.floats(0.0, 5.0), st.floats(2.0, 60.0), st.integers(0, 2**31 - 1))
def test_the_error_has_its_spread_and_correlation_and_is_continuous(position_sd, heading_sd, tau, seed) -> None:
    track = NavigationTrack(NavigationErrorConfig(position_sd_m=position_sd, heading_sd_deg=heading_sd,
                                                  correlation_s=tau), seed, 3600.0)
    v = track.values
    if 3600.0 / (2 * tau) >= 60:  # enough independent stretches for the spread
        assert np.std(v[:, 0]) == pytest.approx(position_sd, rel=0.4)
        if heading_sd > 0:
            assert np.std(v[:, 2]) == pytest.approx(math.radians(heading_sd), rel=0.4)
    # one grid step's change has the Gauss-Markov process's sd, sd * sqrt(2 (1 - exp(-dt / tau))): not white noise
    step = position_sd * math.sqrt(2 * (1 - math.exp(-GRID_S / tau)))
    assert np.std(np.diff(v[:, 0])) == pytest.approx(step, rel=0.15)
    # between two grid points the error is the straight line between them, and time past the grid holds the last
    a, b = track.at(40 * GRID_S), track.at(41 * GRID_S)
    mid = track.at(40.5 * GRID_S)
    assert all(m == pytest.approx((x + y) / 2) for m, x, y in zip(mid, a, b))
    assert track.at(1e9) == track.at(1e8) == tuple(float(x) for x in v[-1])
