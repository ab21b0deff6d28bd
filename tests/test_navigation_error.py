"""The simulator's navigation error (`SimConfig.navigation_error`): the agent's poses and frames carry the UAV's
estimate, the pictures and the referee the truth, and the error is a function of simulated time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.generator import GeneratorRequest, generate_scenario
from sim import BuiltinSimulator, FlyPath, NavigationError, NavigationTrack, SimConfig

SMALL = dict(width=64, height=48, shadow_resolution_m=2.0)
ERROR = NavigationError(position_sd_m=2.0, heading_sd_deg=2.0, correlation_s=30.0)


@pytest.fixture(scope="module")
def scenario():
    return generate_scenario(GeneratorRequest(seed=50002))


def _flown(config: SimConfig, scenario, seconds: float = 6.0):
    """Reset, fly a leg, and return the simulator with every frame (one per 0.5 s) on the way."""
    sim = BuiltinSimulator(config)
    frames = [sim.reset(scenario)]
    p = sim.pose()
    sim.command(FlyPath(((p.x + 40.0, p.y, p.z),), 8.0))
    for _ in range(int(seconds / 0.5)):
        sim.step(0.5)
        frames.append(sim.frame())
    return sim, frames


def test_the_frames_are_seen_from_the_truth_and_stamped_with_the_estimate(scenario) -> None:
    exact, ref = _flown(SimConfig(**SMALL), scenario)
    drifting, got = _flown(SimConfig(**SMALL, navigation_error=ERROR), scenario)
    try:
        track = NavigationTrack(ERROR, scenario.world.seed, scenario.mission.time_limit_s)
        dx, dy, dyaw = track.at(0.0)
        # the first frame: the same true pose, so the same pixels, but another stamped pose
        assert np.array_equal(ref[0].rgb, got[0].rgb) and np.array_equal(ref[0].depth, got[0].depth)
        assert got[0].pose.x == pytest.approx(ref[0].pose.x + dx) and got[0].pose.y == pytest.approx(ref[0].pose.y + dy)
        assert got[0].pose.yaw == pytest.approx(ref[0].pose.yaw + dyaw)
        assert math.hypot(dx, dy) > 0.1
        # later: the stamp is the true pose plus the error at its time, and the stamped camera stands there too
        true, ex, ey = drifting.true_pose(), *track.at(got[-1].t)[:2]
        assert got[-1].pose.x == pytest.approx(true.x + ex) and got[-1].pose.y == pytest.approx(true.y + ey)
        assert np.allclose(got[-1].camera.position, got[-1].pose.position)
        # the leg was commanded relative to the estimate at the command, so it is truly the exact simulator's leg:
        # every picture is the same, every stamp is off
        assert all(np.array_equal(a.rgb, b.rgb) for a, b in zip(ref, got))
        assert all(a.pose != b.pose for a, b in zip(ref, got))
    finally:
        exact.close()
        drifting.close()


def test_a_path_is_flown_by_the_estimate(scenario) -> None:
    sim = BuiltinSimulator(SimConfig(**SMALL, navigation_error=ERROR))
    try:
        sim.reset(scenario)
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
    finally:
        sim.close()


def test_rewinding_replays_the_same_estimates(scenario) -> None:
    sim = BuiltinSimulator(SimConfig(**SMALL, navigation_error=ERROR))
    try:
        sim.reset(scenario)
        p = sim.pose()
        sim.command(FlyPath(((p.x + 40.0, p.y, p.z),), 8.0))
        sim.step(1.0)
        mark = sim.checkpoint()
        first = [(sim.step(0.5).pose, sim.frame().camera.position.copy()) for _ in range(4)]
        sim.restore(mark)
        again = [(sim.step(0.5).pose, sim.frame().camera.position.copy()) for _ in range(4)]
        assert [a for a, _ in first] == [a for a, _ in again]
        assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(first, again))
    finally:
        sim.close()


def test_without_an_error_the_estimate_is_the_truth(scenario) -> None:
    sim, frames = _flown(SimConfig(**SMALL), scenario, seconds=2.0)
    try:
        assert sim.pose() == sim.true_pose()
        assert frames[-1].pose == sim.true_pose()
    finally:
        sim.close()


@settings(max_examples=25, deadline=None)
@given(st.floats(0.1, 5.0), st.floats(0.0, 5.0), st.floats(2.0, 300.0), st.integers(0, 2**31 - 1))
def test_the_error_has_its_stationary_spread_and_is_continuous(position_sd, heading_sd, tau, seed) -> None:
    track = NavigationTrack(NavigationError(position_sd_m=position_sd, heading_sd_deg=heading_sd, correlation_s=tau),
                            seed, 20_000.0)
    v = track.values
    n_eff = len(v) * 0.25 / (2 * tau)  # about that many independent stretches
    if n_eff >= 100:
        assert np.std(v[:, 0]) == pytest.approx(position_sd, rel=0.35)
        if heading_sd > 0:
            assert np.std(v[:, 2]) == pytest.approx(math.radians(heading_sd), rel=0.35)
    # between two grid points the error is the straight line between them, and time past the grid holds the last
    a, b = track.at(100.0), track.at(100.25)
    mid = track.at(100.125)
    assert all(m == pytest.approx((x + y) / 2) for m, x, y in zip(mid, a, b))
    assert track.at(1e9) == track.at(1e8) == tuple(float(x) for x in v[-1])
