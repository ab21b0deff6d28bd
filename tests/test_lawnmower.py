"""The baseline lawnmower: swath geometry, boustrophedon coverage, and the planner on generated scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon, box

from mission.generator import GeneratorRequest, generate_scenario
from snac import LawnmowerPlanner, Navigator, Plan, Planner, boustrophedon, prior_state, swath_width
from snac.lawnmower import lane_angle, sweep_lanes

TRACKING_ERROR_M = 1.5


def coverage_gap(polygon: Polygon, path: list[tuple[float, float]], step: float = 1.0) -> float:
    """The largest distance from a grid point inside the polygon to the path."""
    line = LineString(path) if len(path) > 1 else Point(path[0])
    x0, y0, x1, y1 = polygon.bounds
    xs, ys = np.meshgrid(np.arange(x0, x1 + 1e-9, step), np.arange(y0, y1 + 1e-9, step))
    pts = shapely.points(xs.ravel(), ys.ravel())
    inside = pts[shapely.covers(polygon, pts)]
    return float(shapely.distance(line, inside).max())


# ---------------------------------------------------------------- swath
def test_swath_width_matches_a_hand_computation() -> None:
    # 30 m up, pitched 50 deg down: slant range 30 / sin 50 = 39.16 m; hfov 90 -> 2 x 39.16 x tan 45 = 78.33 m
    assert swath_width(30.0, overlap=0.0) == pytest.approx(78.324, abs=1e-3)
    assert swath_width(30.0) == pytest.approx(0.9 * 78.324, abs=1e-3)
    # straight down with a 60 deg field of view: 2 h tan 30
    assert swath_width(40.0, hfov_deg=60.0, pitch_deg=-90.0, overlap=0.0) == pytest.approx(2 * 40 * math.tan(math.pi / 6))
    for bad in ({"altitude_m": 0.0}, {"altitude_m": 30.0, "pitch_deg": 0.0}, {"altitude_m": 30.0, "overlap": 1.0},
                {"altitude_m": 30.0, "hfov_deg": 180.0}):
        with pytest.raises(ValueError):
            swath_width(**bad)  # type: ignore[arg-type]


# ---------------------------------------------------------------- boustrophedon
def test_boustrophedon_covers_a_rectangle() -> None:
    rect = box(0, 0, 120, 70)
    path = boustrophedon(rect, 20.0)
    assert lane_angle(rect) == pytest.approx(0.0) or lane_angle(rect) == pytest.approx(math.pi)
    assert len(path) == 2 * 4  # 70 m across at 20 m: 4 lanes along the long side
    assert coverage_gap(rect, path) <= 10.0 + 1e-6
    ys = sorted({round(y, 6) for _, y in path})
    assert np.allclose(np.diff(ys), 20.0)


def test_boustrophedon_covers_a_rotated_rectangle_along_its_long_side() -> None:
    rect = shapely.affinity.rotate(box(-60, -20, 60, 20), 0.3, origin=(0, 0), use_radians=True)
    assert lane_angle(rect) == pytest.approx(0.3)
    path = boustrophedon(rect, 15.0)
    assert coverage_gap(rect, path) <= 7.5 + 1e-6
    assert len(path) == 2 * 3


@pytest.mark.parametrize("angle", [None, 0.0, math.pi / 2, 0.4])
def test_boustrophedon_covers_an_l_shape(angle: float | None) -> None:
    ell = box(0, 0, 100, 100).difference(box(50, 50, 100, 100))
    path = boustrophedon(ell, 20.0, angle_rad=angle)
    tol = 1e-6 if angle is None or angle in (0.0, math.pi / 2) else 20.0 / 2 * 0.6  # slanted cells clip corners
    assert coverage_gap(ell, path) <= 10.0 + tol


@pytest.mark.parametrize("polygon", [
    box(0, 0, 100, 60),
    box(0, 0, 100, 100).difference(box(50, 50, 100, 100)),
    Polygon([(0, 0), (100, 0), (100, 80), (60, 80), (60, 30), (40, 30), (40, 80), (0, 80)]),  # a U
    Polygon([(0, 0), (90, 10), (70, 70), (20, 50)]),
    box(0, 0, 100, 100).difference(box(40, 40, 60, 60)),  # a hole
])
def test_lanes_stay_inside_the_polygon(polygon: Polygon) -> None:
    grown = polygon.buffer(1e-6)
    cells = sweep_lanes(polygon, 12.0)
    assert cells
    for lanes in cells:
        for a, b in lanes:
            assert grown.covers(LineString([a, b]))
    path = boustrophedon(polygon, 12.0)
    assert sum(len(lanes) for lanes in cells) * 2 == len(path)


def test_boustrophedon_u_shape_covers_both_arms() -> None:
    u = Polygon([(0, 0), (100, 0), (100, 80), (60, 80), (60, 30), (40, 30), (40, 80), (0, 80)])
    path = boustrophedon(u, 12.0, angle_rad=0.0)
    assert coverage_gap(u, path) <= 6.0 + 1e-6


def test_headland_shrinks_the_region() -> None:
    path = boustrophedon(box(0, 0, 100, 50), 10.0, headland_m=5.0)
    xs, ys = [p[0] for p in path], [p[1] for p in path]
    assert min(xs) == pytest.approx(5.0) and max(xs) == pytest.approx(95.0)
    assert min(ys) >= 5.0 and max(ys) <= 45.0


def test_degenerate_polygons_give_nothing() -> None:
    assert boustrophedon(Polygon(), 10.0) == []
    assert boustrophedon([(0, 0), (10, 10), (20, 20)], 10.0) == []
    assert boustrophedon(box(0, 0, 8, 8), 10.0, headland_m=5.0) == []
    with pytest.raises(ValueError, match="swath_m"):
        boustrophedon(box(0, 0, 10, 10), 0.0)


def test_start_picks_the_nearest_entry() -> None:
    path = boustrophedon(box(0, 0, 100, 40), 10.0, start=(100, 40))
    assert path[0] == pytest.approx((100, 35))


# ---------------------------------------------------------------- planner
def _segments_clear(points: list[tuple[float, float]], kozs: list[Polygon]) -> None:
    grown = [k.buffer(TRACKING_ERROR_M) for k in kozs]
    for i, (a, b) in enumerate(zip(points, points[1:])):
        seg = LineString([a, b]) if a != b else Point(a)
        for k, g in enumerate(grown):
            assert not g.intersects(seg), f"segment {i} {a}->{b} comes within {TRACKING_ERROR_M} m of KOZ {k}"


@pytest.mark.parametrize("seed", range(50000, 50012))
def test_planner_on_generated_scenarios(seed: int) -> None:
    m = generate_scenario(GeneratorRequest(seed=seed)).mission
    nav = Navigator.for_mission(m, bounds=(-250, -250, 250, 250))
    planner = LawnmowerPlanner(m, nav, swath_width(m.altitude_m), np.random.default_rng(seed))
    assert isinstance(planner, Planner)
    start = (m.start.x, m.start.y)
    plan = planner.plan(prior_state(m, nav, start))
    assert isinstance(plan, Plan) and len(plan.waypoints) == len(plan.legs)
    assert all(w[2] == m.altitude_m for w in plan.waypoints)
    assert set(plan.legs) <= {"transit"} | {a.id for a in m.aois}
    assert set(plan.aois()) == {a.id for a in m.aois}
    assert plan.aois() == list(planner.order)
    points = [start, *(w[:2] for w in plan.waypoints)]
    _segments_clear(points, [Polygon(k.polygon) for k in m.kozs])
    # every sweep stays in its AOI, and the plan is reproducible from the seed
    for aoi in m.aois:
        poly = Polygon(aoi.polygon).buffer(1e-6)
        swept = [w[:2] for w, leg in zip(plan.waypoints, plan.legs) if leg == aoi.id]
        assert all(poly.covers(Point(p)) for p in swept) or nav.inflated.intersects(poly)
    again = LawnmowerPlanner(m, nav, swath_width(m.altitude_m), np.random.default_rng(seed)).plan(prior_state(m, nav, start))
    assert again == plan


def test_planner_routes_sweeps_around_a_koz_inside_the_aoi() -> None:
    """A KOZ cutting an AOI in two: lanes are clipped to the margin and the joins detour round it."""
    from mission.schema import AOI, EOI, KOZ, Mission, Start

    m = Mission(start=Start(x=-200, y=0, z=30), eois=[EOI(id="e", description="a red sedan")],
                aois=[AOI(id="a", polygon=[(-50, -40), (50, -40), (50, 40), (-50, 40)], priors={"e": 1.0})],
                kozs=[KOZ(id="k", polygon=[(-5, -60), (5, -60), (5, 30), (-5, 30)])])
    nav = Navigator.for_mission(m)
    plan = LawnmowerPlanner(m, nav, 15.0, np.random.default_rng(0)).plan(prior_state(m, nav, (-200.0, 0.0)))
    points = [(-200.0, 0.0), *(w[:2] for w in plan.waypoints)]
    koz = Polygon(m.kozs[0].polygon)
    _segments_clear(points, [koz])
    for a, b in zip(points, points[1:]):
        assert koz.distance(LineString([a, b])) >= nav.margin_m - 1e-6
    region = Polygon(m.aois[0].polygon).difference(koz.buffer(5.0))
    swept = [w[:2] for w, leg in zip(plan.waypoints, plan.legs) if leg == "a"]
    assert coverage_gap(region, swept) <= 7.5 + 1e-3
    assert plan.legs[0] == "transit" or plan.legs[0] == "a"


def test_plan_validates_its_fields() -> None:
    with pytest.raises(ValueError, match="leg labels"):
        Plan(waypoints=((0.0, 0.0, 30.0),), legs=())
    with pytest.raises(ValueError, match="finite"):
        Plan(waypoints=((0.0, math.nan, 30.0),), legs=("transit",))


def test_a_shifted_sweep_flies_over_the_gaps_between_the_lanes() -> None:
    lanes = [y for cell in sweep_lanes(box(0, 0, 100, 60), 20.0, angle_rad=0.0) for (_, y), _ in cell]
    moved = [y for cell in sweep_lanes(box(0, 0, 100, 60), 20.0, angle_rad=0.0, shift=0.5) for (_, y), _ in cell]
    assert sorted(lanes) == pytest.approx([10.0, 30.0, 50.0])
    assert sorted(moved) == pytest.approx([20.0, 40.0])
