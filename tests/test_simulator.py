"""The built-in simulator through its public interface: the Environment protocol, UAV kinematics,
keep-out-zone events, collisions, prior maps and command validation."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

import mission
from mission.maps import BEV_CLASSES
from sim import BuiltinSimulator, Collision, Environment, EnvironmentSettings, FlyPath, Hover, SimConfig, UAVLimits
from sim import environments as sim_environments

# Tiny camera and a coarse shadow map: these tests are about flight, not pictures.
FAST = SimConfig(width=8, height=8, shadow_resolution_m=5.0)
LIMITS = UAVLimits()
DT = FAST.physics_dt_s
GEN_SEED = 50000


def scenario(start: tuple[float, float, float] = (0.0, 0.0, 20.0), *, kozs: list[dict[str, Any]] | None = None,
             generate: bool = False, seed: int = 1, size_m: float = 300.0,
             cars: list[dict[str, Any]] | None = None, check: bool = True) -> mission.Scenario:
    return mission.parse_scenario(check=check, data={
        "format": "neusis-scenario/1",
        "mission": {
            "start": {"x": start[0], "y": start[1], "z": start[2], "yaw": 0.0},
            "eois": [{"id": "eoi1", "description": "a red SUV"}],
            "aois": [{"id": "aoi1", "polygon": [[-40.0, -40.0], [40.0, -40.0], [40.0, 40.0], [-40.0, 40.0]]}],
            "kozs": kozs or [],
        },
        "world": {"seed": seed, "size_m": size_m, "generate": generate, "cars": cars or []},
    })


def box_koz(koz_id: str, x0: float, y0: float, x1: float, y1: float) -> dict[str, Any]:
    return {"id": koz_id, "polygon": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}


def fly(sim: BuiltinSimulator, duration_s: float, dt: float = DT) -> tuple[np.ndarray, list, list, list[float], list[bool]]:
    """Step for duration_s; return poses (N x 4: x, y, z, yaw; the first is the start), all KOZ events,
    collisions, times and idle flags."""
    p = sim.pose()
    positions = [(p.x, p.y, p.z, p.yaw)]
    events, hits, times, idle = [], [], [sim.time_s], [False]
    for _ in range(int(round(duration_s / dt))):
        r = sim.step(dt)
        positions.append((r.pose.x, r.pose.y, r.pose.z, r.pose.yaw))
        events += r.koz_events
        hits += r.collisions
        times.append(r.t)
        idle.append(r.idle)
    return np.array(positions), events, hits, times, idle


@pytest.fixture
def sim() -> BuiltinSimulator:
    s = BuiltinSimulator(FAST)
    yield s
    s.close()


# ------------------------------------------------------------------------------------------------ protocol

def test_fresh_simulator_satisfies_environment_protocol() -> None:
    assert isinstance(BuiltinSimulator(FAST), Environment)


def test_reset_simulator_satisfies_environment_protocol(sim: BuiltinSimulator) -> None:
    frame = sim.reset(scenario())
    assert isinstance(sim, Environment)
    assert isinstance(frame, mission.Frame) and frame.index == 0 and frame.t == 0.0
    assert sim.time_s == 0.0
    assert (sim.pose().x, sim.pose().y, sim.pose().z) == (0.0, 0.0, 20.0)


@pytest.mark.parametrize("call", [
    lambda s: s.step(0.1),
    lambda s: s.frame(),
    lambda s: s.command(Hover()),
    lambda s: s.prior_maps(),
    lambda s: s.object_names(),
    lambda s: s.render(mission.CameraPose.from_angles(0, 0, 10, 0, -1)),
], ids=["step", "frame", "command", "prior_maps", "object_names", "render"])
def test_calls_before_reset_raise_runtime_error(call) -> None:
    s = BuiltinSimulator(FAST)
    with pytest.raises(RuntimeError, match=r"reset"):
        call(s)


def test_pose_before_reset_raises_runtime_error() -> None:
    with pytest.raises(RuntimeError, match=r"reset"):
        BuiltinSimulator(FAST).pose()


def test_close_is_idempotent_and_works_before_reset(sim: BuiltinSimulator) -> None:
    sim.close()
    sim.reset(scenario())
    sim.close()
    sim.close()
    with pytest.raises(RuntimeError):
        sim.step(0.1)


# ------------------------------------------------------------------------------------------------ kinematics

@pytest.fixture(scope="module")
def straight_flight() -> tuple[np.ndarray, list[float], list[bool]]:
    """FlyPath from (0, 0, 20) to (100, 0, 20) at 10 m/s, for 25 s."""
    s = BuiltinSimulator(FAST)
    s.reset(scenario())
    s.command(FlyPath(((100.0, 0.0, 20.0),), 10.0))
    pos, _, _, times, idle = fly(s, 25.0)
    s.close()
    return pos, times, idle


def _velocities(pos: np.ndarray) -> np.ndarray:
    return np.diff(pos[:, :3], axis=0) / DT


def test_speed_never_exceeds_the_commanded_speed(straight_flight) -> None:
    pos, _, _ = straight_flight
    speed = np.linalg.norm(_velocities(pos), axis=1)
    assert speed.max() <= 10.0 + 1e-6
    assert speed.max() > 9.9  # it does reach cruise speed on 100 m


def test_acceleration_never_exceeds_max_accel(straight_flight) -> None:
    pos, _, _ = straight_flight
    v = np.vstack([np.zeros(3), _velocities(pos)])  # starts at rest
    accel = np.linalg.norm(np.diff(v, axis=0), axis=1) / DT
    assert accel.max() <= LIMITS.max_accel_mps2 + 1e-6


def test_arrives_then_stays_idle(straight_flight) -> None:
    pos, times, idle = straight_flight
    end = pos[-1, :3]
    assert math.dist(end, (100.0, 0.0, 20.0)) < LIMITS.waypoint_tolerance_m
    first_idle = idle.index(True)
    assert all(idle[first_idle:]), "once idle, the UAV should stay idle"
    still = pos[first_idle:, :3]
    assert np.abs(still - still[0]).max() < 1e-6
    assert math.dist(still[0], (100.0, 0.0, 20.0)) < LIMITS.waypoint_tolerance_m
    # it never overshot the waypoint nor left the straight line
    assert pos[:, 0].max() <= 100.0 + LIMITS.waypoint_tolerance_m
    assert np.abs(pos[:, 1]).max() < 1e-9 and np.abs(pos[:, 2] - 20.0).max() < 1e-9


def test_time_taken_matches_trapezoid_profile(straight_flight) -> None:
    pos, times, idle = straight_flight
    d, v, a = 100.0, 10.0, LIMITS.max_accel_mps2
    analytic = d / v + v / a  # 13.33 s: accelerate, cruise, decelerate
    t_idle = times[idle.index(True)]
    t_close = next(t for t, p in zip(times, pos) if math.dist(p[:3], (100.0, 0.0, 20.0)) < 0.5)
    assert t_close > analytic - 1.0
    assert abs(t_idle - analytic) < 0.1 * analytic, f"took {t_idle:.2f} s, trapezoid {analytic:.2f} s"


def test_climb_rate_is_limited(sim: BuiltinSimulator) -> None:
    sim.reset(scenario((0.0, 0.0, 5.0)))
    sim.command(FlyPath(((10.0, 0.0, 65.0), (10.0, 0.0, 10.0)), 10.0))
    pos, *_ = fly(sim, 60.0)
    vz = _velocities(pos)[:, 2]
    assert np.abs(vz).max() <= LIMITS.max_climb_mps + 1e-6
    assert vz.max() > LIMITS.max_climb_mps - 0.05 and vz.min() < -(LIMITS.max_climb_mps - 0.05)
    assert pos[:, 2].max() > 64.0
    # 60 m of climb at <= 3 m/s takes at least 20 s
    k = int(np.argmax(pos[:, 2] > 64.0))
    assert k * DT >= 59.0 / LIMITS.max_climb_mps


def _yaw_steps(pos: np.ndarray) -> np.ndarray:
    return np.abs(np.remainder(np.diff(pos[:, 3]) + math.pi, 2 * math.pi) - math.pi)


def test_yaw_rate_is_limited_on_a_turning_path(sim: BuiltinSimulator) -> None:
    sim.reset(scenario())
    sim.command(FlyPath(((40.0, 0.0, 20.0), (40.0, 40.0, 20.0), (0.0, 0.0, 20.0), (-30.0, 5.0, 20.0)), 10.0))
    pos, *_ = fly(sim, 40.0)
    steps = _yaw_steps(pos)
    assert steps.max() <= LIMITS.max_yaw_rate_rps * DT + 1e-9
    assert steps.max() > 0.9 * LIMITS.max_yaw_rate_rps * DT  # the turns do saturate the yaw rate
    # once the heading of the velocity has been steady for 2 s at speed, the nose points along it
    v = _velocities(pos)
    heading = np.arctan2(v[:, 1], v[:, 0])
    speed = np.hypot(v[:, 0], v[:, 1])
    window = int(round(2.0 / DT))
    steady = [k for k in range(window, len(v))
              if speed[k - window:k + 1].min() > 1.0
              and np.abs(np.remainder(heading[k - window:k + 1] - heading[k] + math.pi, 2 * math.pi)
                         - math.pi).max() < 1e-6]
    assert len(steady) > 20
    for k in steady:
        assert abs(math.remainder(pos[k + 1, 3] - heading[k], 2 * math.pi)) < 1e-3, k


def test_fixed_yaw_is_reached_at_the_limited_rate(sim: BuiltinSimulator) -> None:
    sim.reset(scenario())  # yaw 0
    sim.command(FlyPath(((0.0, 30.0, 20.0),), 5.0, yaw=math.pi))
    pos, *_ = fly(sim, 5.0)
    steps = _yaw_steps(pos)
    assert steps.max() <= LIMITS.max_yaw_rate_rps * DT + 1e-9
    # pi rad at 90 deg/s takes 2 s
    reached = np.abs(np.remainder(pos[:, 3], 2 * math.pi) - math.pi) < 1e-6
    k = int(np.argmax(reached))
    assert reached[k] and k * DT == pytest.approx(math.pi / LIMITS.max_yaw_rate_rps, abs=2 * DT)
    assert np.all(reached[k:])


def test_hover_stops_with_limited_deceleration(sim: BuiltinSimulator) -> None:
    sim.reset(scenario())
    sim.command(FlyPath(((200.0, 0.0, 20.0),), 10.0))
    fly(sim, 6.0)
    sim.command(Hover())
    pos, _, _, times, idle = fly(sim, 8.0)
    v = _velocities(pos)
    accel = np.linalg.norm(np.diff(v, axis=0), axis=1) / DT
    assert accel.max() <= LIMITS.max_accel_mps2 + 1e-6
    assert idle[-1] and np.linalg.norm(v[-1]) < 0.05
    # stopping from 10 m/s at 3 m/s^2 takes about 3.3 s and ~16.7 m
    assert pos[-1, 0] - pos[0, 0] == pytest.approx(10.0 ** 2 / (2 * LIMITS.max_accel_mps2) + 10.0 * DT, abs=1.5)


def test_one_long_step_equals_many_physics_steps() -> None:
    a, b = BuiltinSimulator(FAST), BuiltinSimulator(FAST)
    try:
        for s in (a, b):
            s.reset(scenario())
            s.command(FlyPath(((50.0, 20.0, 30.0),), 8.0))
        ra = a.step(2.0)
        for _ in range(40):
            rb = b.step(DT)
        assert ra.t == pytest.approx(2.0) and a.time_s == pytest.approx(2.0)
        assert rb.t == pytest.approx(2.0)
        assert (ra.pose.x, ra.pose.y, ra.pose.z) == pytest.approx((rb.pose.x, rb.pose.y, rb.pose.z), abs=1e-9)
        r0 = a.step(0.0)
        assert r0.t == ra.t and r0.pose == ra.pose
    finally:
        a.close()
        b.close()


# ------------------------------------------------------------------------------------------------ KOZ events

KOZ1 = box_koz("koz1", 40.0, -10.0, 60.0, 10.0)


@pytest.mark.parametrize("altitude", [20.0, 110.0])
def test_crossing_a_koz_reports_entry_then_exit(sim: BuiltinSimulator, altitude: float) -> None:
    sim.reset(scenario((0.0, 0.0, altitude), kozs=[KOZ1, box_koz("koz2", -60.0, 50.0, -40.0, 70.0)]))
    sim.command(FlyPath(((100.0, 0.0, altitude),), 10.0))
    pos, events, _, times, _ = fly(sim, 20.0)
    assert [(e.koz_id, e.entered) for e in events] == [("koz1", True), ("koz1", False)]
    enter, leave = events
    assert 40.0 < enter.x <= 40.0 + 10.0 * DT + 1e-9 and abs(enter.y) < 1e-9
    assert 60.0 < leave.x <= 60.0 + 10.0 * DT + 1e-9
    # entering at x = 40 m: after 3.33 s of acceleration (16.7 m) and 2.33 s of cruise
    assert enter.t == pytest.approx(10.0 / 3.0 + (40.0 - 50.0 / 3.0) / 10.0, abs=0.1)
    assert leave.t - enter.t == pytest.approx(2.0, abs=0.1)  # 20 m at 10 m/s
    # the event time is the time of the step that crossed
    k = int(np.argmax(pos[:, 0] > 40.0))
    assert enter.t == pytest.approx(times[k])


def test_path_around_a_koz_reports_nothing(sim: BuiltinSimulator) -> None:
    sim.reset(scenario(kozs=[KOZ1]))
    sim.command(FlyPath(((50.0, 30.0, 20.0), (100.0, 0.0, 20.0)), 10.0))
    pos, events, *_ = fly(sim, 30.0)
    assert events == []
    assert math.dist(pos[-1, :3], (100.0, 0.0, 20.0)) < 1.0  # it did get past


def test_starting_inside_a_koz_reports_only_the_exit(sim: BuiltinSimulator) -> None:
    with pytest.raises(mission.ScenarioError, match="inside KOZ"):  # validation rejects such a start
        scenario((50.0, 0.0, 20.0), kozs=[KOZ1])
    sim.reset(scenario((50.0, 0.0, 20.0), kozs=[KOZ1], check=False))
    sim.command(FlyPath(((100.0, 0.0, 20.0),), 10.0))
    _, events, *_ = fly(sim, 10.0)
    assert [(e.koz_id, e.entered) for e in events] == [("koz1", False)]


coord = st.floats(-90.0, 90.0, allow_nan=False)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x0=coord, y0=coord, w=st.floats(2.0, 40.0), h=st.floats(2.0, 40.0),
       sx=coord, sy=coord, ex=coord, ey=coord, speed=st.floats(2.0, 10.0))
def test_koz_event_iff_the_sampled_path_enters(x0, y0, w, h, sx, sy, ex, ey, speed) -> None:
    poly = shapely.box(x0, y0, x0 + w, y0 + h)
    assume(math.hypot(ex - sx, ey - sy) > 1.0)
    assume(poly.exterior.distance(Point(sx, sy)) > 0.1 and not poly.contains(Point(sx, sy)))
    s = BuiltinSimulator(FAST)
    try:
        s.reset(scenario((sx, sy, 15.0), kozs=[box_koz("k", x0, y0, x0 + w, y0 + h)]))
        s.command(FlyPath(((ex, ey, 15.0),), speed))
        duration = math.hypot(ex - sx, ey - sy) / speed + speed / LIMITS.max_accel_mps2 + 3.0
        pos, events, *_ = fly(s, duration)
    finally:
        s.close()
    flown = LineString([(float(x), float(y)) for x, y in pos[:, :2]])
    touched = flown.intersects(poly)  # at physics sub-step resolution: corner clips count
    entries = [e for e in events if e.entered]
    assert bool(entries) == touched
    # entries and exits alternate, starting with an entry, and each is reported where it happened
    assert [e.entered for e in events] == [k % 2 == 0 for k in range(len(events))]
    assert all(e.koz_id == "k" for e in events)
    for e in events:
        assert poly.distance(Point(e.x, e.y)) <= speed * DT + 1e-6
    # independent of sampling: a path that crosses the box well inside must enter it, and one that stays
    # clear of it by more than the waypoint tolerance never does
    segment = LineString([(sx, sy), (ex, ey)])
    if segment.intersects(poly.buffer(-0.6)):
        assert entries
    if segment.distance(poly) > LIMITS.waypoint_tolerance_m:
        assert not events


# ------------------------------------------------------------------------------------------------ collisions

@pytest.fixture(scope="module")
def gen_sim() -> BuiltinSimulator:
    s = BuiltinSimulator(FAST)
    s.reset(scenario(generate=True, seed=GEN_SEED, size_m=500.0))
    yield s
    s.close()


def _approach(sim: BuiltinSimulator, z: float) -> tuple[Any, tuple[float, float], tuple[float, float]]:
    """A house and a start point 15 m off its side from which the straight path to its centre at height z
    meets nothing solid but the house, and 2 m above its ridge meets nothing at all (checked against the
    prior occupancy grid)."""
    occ = sim.prior_maps().occupancy
    for house in sim.world.layout.houses:
        b = house.box
        n = np.array([-math.sin(b.yaw), math.cos(b.yaw)])
        start = np.array([b.cx, b.cy]) + (b.width / 2 + 15.0) * n
        poly = b.polygon().buffer(1.0)
        ts = np.linspace(0.0, 1.0, 200)
        pts = start[None] + ts[:, None] * (np.array([b.cx, b.cy]) - start)[None]
        hit = occ.is_occupied(np.column_stack([pts, np.full(len(pts), z)]))
        high = occ.is_occupied(np.column_stack([pts, np.full(len(pts), house.height + 2.0)]))
        if not hit[0] and not high.any() and all(poly.contains(Point(p)) for p in pts[hit]) and \
                abs(start).max() < 240 and house.wall_height > z + 0.5:
            return house, (float(start[0]), float(start[1])), (b.cx, b.cy)
    pytest.fail("no house with a clear approach in the generated world")


def test_flying_into_a_house_at_3m_is_a_collision(gen_sim: BuiltinSimulator) -> None:
    house, start, centre = _approach(gen_sim, 3.0)
    s = BuiltinSimulator(FAST)
    try:
        s.reset(scenario((start[0], start[1], 3.0), generate=True, seed=GEN_SEED, size_m=500.0))
        s.command(FlyPath(((centre[0], centre[1], 3.0),), 5.0))
        _, _, hits, _, _ = fly(s, 15.0)
    finally:
        s.close()
    assert len(hits) == 1, hits  # one collision on entering, not one per step inside
    c = hits[0]
    assert isinstance(c, Collision)
    assert house.box.polygon().buffer(1.0).contains(Point(c.x, c.y))
    assert c.z == pytest.approx(3.0, abs=1e-6)
    # 15 m to the wall: 5/3 s accelerating to 5 m/s (4.2 m), then cruise; +-1 m of voxel rounding
    assert c.t == pytest.approx(5.0 / 3.0 + (15.0 - 25.0 / 6.0) / 5.0, abs=0.4)


def test_flying_over_the_same_house_is_not_a_collision(gen_sim: BuiltinSimulator) -> None:
    house, start, centre = _approach(gen_sim, 3.0)
    z = house.height + 2.0
    s = BuiltinSimulator(FAST)
    try:
        s.reset(scenario((start[0], start[1], z), generate=True, seed=GEN_SEED, size_m=500.0))
        s.command(FlyPath(((centre[0], centre[1], z), (centre[0] + 5.0, centre[1], z)), 5.0))
        _, _, hits, _, _ = fly(s, 15.0)
    finally:
        s.close()
    assert hits == []


def test_flying_into_the_ground_is_a_collision(sim: BuiltinSimulator) -> None:
    sim.reset(scenario((0.0, 0.0, 2.0)))
    sim.command(FlyPath(((5.0, 0.0, -3.0),), 3.0))
    _, _, hits, _, _ = fly(sim, 6.0)
    assert len(hits) == 1 and hits[0].z < 0.0


# ------------------------------------------------------------------------------------------------ prior maps

def _code(name: str) -> int:
    return BEV_CLASSES.index(name)


def test_bev_is_building_at_every_house_centre(gen_sim: BuiltinSimulator) -> None:
    bev = gen_sim.prior_maps().bev
    houses = gen_sim.world.layout.houses
    assert len(houses) > 20
    xs = np.array([h.box.cx for h in houses])
    ys = np.array([h.box.cy for h in houses])
    assert np.all(bev.class_at(xs, ys) == _code("building"))


def test_bev_is_road_at_road_centres(gen_sim: BuiltinSimulator) -> None:
    layout = gen_sim.world.layout
    bev = gen_sim.prior_maps().bev
    roads = [p.box for p in layout.patches if p.kind == "road"]
    assert roads
    trees = [(t.x, t.y, t.canopy_radius) for t in layout.trees]
    checked = 0
    for r in roads:
        u = np.array([math.cos(r.yaw), math.sin(r.yaw)])
        for s in np.arange(-r.length / 2 + 5.0, r.length / 2 - 5.0, 7.0):
            x, y = r.cx + s * u[0], r.cy + s * u[1]
            # away from crossings (other roads' sidewalks) and from overhanging canopies
            if any(q is not r and q.polygon().buffer(4.0).contains(Point(x, y)) for q in roads):
                continue
            if any(math.hypot(x - tx, y - ty) < tr + 1.0 for tx, ty, tr in trees):
                continue
            assert BEV_CLASSES[int(bev.class_at(np.array([x]), np.array([y]))[0])] == "road", (x, y)
            checked += 1
    assert checked > 50


def test_occupancy_inside_houses_below_wall_height_and_free_above(gen_sim: BuiltinSimulator) -> None:
    occ = gen_sim.prior_maps().occupancy
    for h in gen_sim.world.layout.houses:
        low = [(h.box.cx, h.box.cy, z) for z in (0.5, h.wall_height / 2, h.wall_height - 0.5)]
        assert np.all(occ.is_occupied(np.array(low))), h.id
        assert occ.is_occupied(np.array([[h.box.cx, h.box.cy, h.wall_height + 0.5]]))[0], f"{h.id}: no roof"
        assert not occ.is_occupied(np.array([[h.box.cx, h.box.cy, h.height + 2.0]]))[0], h.id
        # off the grid (above it) reads as free
        assert not occ.is_occupied(np.array([[h.box.cx, h.box.cy, 500.0]]))[0]
    assert occ.height_map().max() <= 40.0


def test_cars_are_not_in_the_occupancy_grid() -> None:
    base = scenario(generate=True, seed=GEN_SEED, size_m=500.0)
    layout = mission.layout_for(base)
    slot = next(s for s in layout.free_slots if s.kind == "driveway")
    with_car = scenario(generate=True, seed=GEN_SEED, size_m=500.0,
                        cars=[{"id": "x1", "type": "suv", "color": "red", "x": slot.x, "y": slot.y,
                               "yaw": slot.yaw}])
    a, b = BuiltinSimulator(FAST), BuiltinSimulator(FAST)
    try:
        a.reset(base)
        b.reset(with_car)
        assert "x1" in b.object_names().values()  # the car is in the scene...
        ma, mb = a.prior_maps(), b.prior_maps()
        assert np.array_equal(ma.occupancy.occupied, mb.occupancy.occupied)  # ...but not in the maps
        assert np.array_equal(ma.bev.classes, mb.bev.classes)
        assert not mb.occupancy.is_occupied(np.array([[slot.x, slot.y, 0.5]]))[0]
        generated = [c for c in b.world.cars if c.id != "x1"]
        assert generated
        centres = np.array([(c.x, c.y, 0.5) for c in generated])  # below any tree canopy
        assert not mb.occupancy.is_occupied(centres).any()
    finally:
        a.close()
        b.close()


# ------------------------------------------------------------------------------------------------ bad commands

@pytest.mark.parametrize("args", [
    ((), 5.0, None),
    (((float("nan"), 0.0, 10.0),), 5.0, None),
    (((0.0, 0.0, 10.0), (1.0, float("inf"), 10.0)), 5.0, None),
    (((0.0, 0.0),), 5.0, None),
    (((10.0, 0.0, 10.0),), float("nan"), None),
    (((10.0, 0.0, 10.0),), 0.0, None),
    (((10.0, 0.0, 10.0),), -5.0, None),
    (((10.0, 0.0, 10.0),), 5.0, float("nan")),
], ids=["no-waypoints", "nan-waypoint", "inf-waypoint", "2d-waypoint", "nan-speed", "zero-speed", "negative-speed",
        "nan-yaw"])
def test_invalid_flypath_is_rejected_on_construction(args) -> None:
    with pytest.raises(ValueError, match="FlyPath"):
        FlyPath(*args)


@pytest.mark.parametrize("dt", [-0.1, -1e-9, float("nan")])
def test_invalid_dt_raises_value_error(sim: BuiltinSimulator, dt: float) -> None:
    sim.reset(scenario())
    with pytest.raises(ValueError, match="dt"):
        sim.step(dt)
    assert sim.time_s == 0.0


def test_unknown_command_raises_type_error(sim: BuiltinSimulator) -> None:
    sim.reset(scenario())
    with pytest.raises(TypeError):
        sim.command("go north")  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------------ path tracking

@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(-80, 80), st.floats(-80, 80)), min_size=1, max_size=6),
       st.floats(2.0, 10.0))
def test_uav_stays_close_to_the_commanded_polyline(points, speed) -> None:
    """Corners are flown slowly enough that the UAV stays within tolerance + corner error of the path."""
    from sim import PointMassUAV, UAVLimits, UAVState

    limits = UAVLimits()
    uav = PointMassUAV(UAVState(np.array([0.0, 0.0, 20.0])), limits)
    path = [np.array([x, y, 20.0]) for x, y in points]
    uav.set_path(path, speed)
    line = shapely.LineString([(0.0, 0.0)] + [(float(p[0]), float(p[1])) for p in path])
    assume(line.length > 1.0)
    worst, t = 0.0, 0.0
    while not uav.idle and t < 600.0:
        uav.step(0.05)
        t += 0.05
        worst = max(worst, line.distance(shapely.Point(uav.state.position[0], uav.state.position[1])))
    assert uav.idle, "the UAV should arrive and stop"
    assert np.linalg.norm(uav.state.position[:2] - path[-1][:2]) < 0.2
    assert worst <= limits.waypoint_tolerance_m + limits.corner_error_m


def test_the_builtin_simulator_takes_its_options_too() -> None:
    env = sim_environments().create("builtin", EnvironmentSettings(options={"hfov_deg": 60.0}))
    try:
        assert env.camera.hfov_deg == 60.0
    finally:
        env.close()
    with pytest.raises(ValueError, match="width, height and perception"):
        sim_environments().create("builtin", EnvironmentSettings(options={"width": 640}))
