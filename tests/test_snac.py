"""SNaC: the selection model (CP-SAT, MiniZinc, greedy, against brute force), the camera footprint, grid
coverage, the oracle bound, and plans that keep out of the inflated KOZs on random layouts."""

from __future__ import annotations

import itertools
import logging
import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon

from mission.camera import project
from mission.frame import CameraIntrinsics, CameraPose
from mission.schema import AOI, EOI, KOZ, Mission, Start
from snac import (Footprint, GridCoverage, Navigator, OptimisedSelection, PlannerContext, SelectionProblem,
                  minizinc_solvers, planners, prior_state, solve_cpsat, solve_greedy, solve_minizinc)
from snac.bound import oracle_search_times, reach_along
from snac.selection import build_problem
from snac.travel import AOITravel
from worldmodel.belief import CoverageMap

FOOTPRINT = Footprint.of_camera(30.0, 320, 240, 160.0, 160.0, -50.0, 60.0)


def problem(n: int, seed: int, horizon: int = 60, t_max: int = 25) -> SelectionProblem:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 150, (n + 1, 2))
    d = [[int(math.ceil(np.linalg.norm(pts[i] - pts[j]) / 10)) if i != j else 0 for j in range(n + 1)]
         for i in range(n + 1)]
    return SelectionProblem(tuple(f"a{i}" for i in range(n)), tuple(float(v) for v in rng.uniform(0.05, 1, n)),
                            tuple(int(v) for v in rng.integers(5, t_max, n)), tuple(tuple(r) for r in d), horizon)


def brute_force(p: SelectionProblem) -> tuple[int, int]:
    """The best objective over every ordered subset of AOIs and every integer exploration time."""
    best = (0, 0)
    n = len(p.aoi_ids)
    for k in range(1, n + 1):
        for order in itertools.permutations(range(n), k):
            for times in itertools.product(*(range(1, p.sweep_s[i] + 1) for i in order)):
                try:
                    best = max(best, p.objective(list(zip(order, times))))
                except ValueError:
                    continue
    return best


# ---------------------------------------------------------------- the selection model
@pytest.mark.parametrize("seed", range(4))
def test_cpsat_reaches_the_brute_force_optimum(seed: int) -> None:
    p = problem(3, seed, horizon=40, t_max=12)
    res = solve_cpsat(p, time_limit_s=20, deterministic_limit=60)
    assert res is not None and res.status == "optimal"
    assert res.objective == p.objective(res.route) == brute_force(p)
    assert res.objective >= solve_greedy(p).objective


@pytest.mark.skipif(not minizinc_solvers(), reason="no `minizinc` binary with Chuffed or Gecode on PATH "
                                                   "(Debian/Ubuntu: apt-get install minizinc; ./setup.sh --dev "
                                                   "installs it where it can)")
@pytest.mark.parametrize("n,seed", [(2, 0), (2, 1), (3, 2), (3, 3)])
def test_cpsat_and_minizinc_reach_the_same_objective(n: int, seed: int) -> None:
    p = problem(n, seed)
    a = solve_cpsat(p, time_limit_s=20, deterministic_limit=60)
    b = solve_minizinc(p, time_limit_s=60)
    assert a is not None and b is not None
    assert (a.status, b.status) == ("optimal", "optimal")
    assert a.objective == b.objective == p.objective(b.route)


def test_objective_refuses_routes_the_model_does_not_allow() -> None:
    p = problem(2, 0, horizon=30)
    with pytest.raises(ValueError, match="repeated"):
        p.objective([(0, 1), (0, 1)])
    with pytest.raises(ValueError, match=r"\(1 to "):
        p.objective([(0, p.sweep_s[0] + 1)])
    with pytest.raises(ValueError, match="after the horizon"):
        SelectionProblem(("a",), (1.0,), (50,), ((0, 10), (10, 0)), 30).objective([(0, 25)])
    with pytest.raises(ValueError, match="2 x 2"):
        SelectionProblem(("a",), (1.0,), (5,), ((0,),), 30)


def test_the_greedy_route_prefers_expected_eois_per_second() -> None:
    # a: 0.9 EOIs in 100 s of sweep, 10 s away; b: 0.5 EOIs in 20 s, 10 s away -> b first
    p = SelectionProblem(("a", "b"), (0.9, 0.5), (100, 20), ((0, 10, 10), (10, 0, 5), (10, 5, 0)), 300)
    assert [p.aoi_ids[i] for i, _ in solve_greedy(p).route] == ["b", "a"]


def test_selection_falls_back_to_greedy_and_says_so(monkeypatch: pytest.MonkeyPatch,
                                                     caplog: pytest.LogCaptureFixture) -> None:
    import snac.selection as sel

    monkeypatch.setattr(sel, "solve_cpsat", lambda *a, **k: None)
    p = problem(3, 1, horizon=200)
    s = OptimisedSelection(None, None, "cpsat", 0.1)  # type: ignore[arg-type]
    with caplog.at_level(logging.WARNING, logger="snac"):
        res = s.solve(p)
    assert res.solver == "greedy" and res.status.startswith("fallback")
    assert res.route == solve_greedy(p).route
    assert "greedy route" in caplog.text


# ---------------------------------------------------------------- footprint
@settings(max_examples=200, deadline=None)
@given(f=st.floats(-20, 120), lat=st.floats(-120, 120), yaw=st.floats(-math.pi, math.pi))
def test_footprint_agrees_with_the_pinhole_camera(f: float, lat: float, yaw: float) -> None:
    """A ground point is in the footprint iff the camera module projects it into the image within range."""
    k = CameraIntrinsics.from_fov(320, 240, math.pi / 2)
    pose = CameraPose.from_angles(3.0, -4.0, 30.0, yaw, math.radians(-50.0))
    c, s = math.cos(yaw), math.sin(yaw)
    ground = np.array([[3.0 + f * c - lat * s, -4.0 + f * s + lat * c, 0.0]])
    uv, front = project(pose, k, ground)
    rng = float(np.linalg.norm(ground[0] - pose.position))
    inside = bool(front[0]) and 0 <= uv[0, 0] <= k.width and 0 <= uv[0, 1] <= k.height and rng <= 60.0
    margin = abs(rng - 60.0) > 1e-6 and (not front[0] or min(abs(uv[0, 0]), abs(uv[0, 0] - k.width),
                                                             abs(uv[0, 1]), abs(uv[0, 1] - k.height)) > 1e-6)
    assume(margin)
    fp = Footprint.of_camera(30.0, k.width, k.height, k.fx, k.fy, -50.0, 60.0)
    assert bool(fp.sees((3.0, -4.0), yaw, ground[:, :2])[0]) == inside


def test_footprint_swath_narrows_with_a_ground_limit() -> None:
    wide = FOOTPRINT.swath_m()
    near = Footprint.of_camera(30.0, 320, 240, 160.0, 160.0, -50.0, 60.0, max_ground_m=25.0)
    assert 2 * 24.0 < near.swath_m() <= 2 * 25.0 < wide
    assert near.ground_reach_m == 25.0


# ---------------------------------------------------------------- coverage
def square_mission(kozs: list[KOZ] | None = None) -> Mission:
    return Mission(start=Start(x=-200, y=0, z=30), eois=[EOI(id="e", description="a red sedan")],
                   aois=[AOI(id="a", polygon=[(-60, -50), (60, -50), (60, 50), (-60, 50)], priors={"e": 0.9})],
                   kozs=kozs or [])


def test_grid_coverage_drops_what_the_coverage_map_has_seen() -> None:
    m = square_mission()
    nav = Navigator.for_mission(m)
    cover = GridCoverage(m, nav, FOOTPRINT)
    state = prior_state(m, nav, (-200.0, 0.0))
    full = cover.sweep("a", (-200.0, 0.0), state)
    assert full and all(Polygon(m.aois[0].polygon).covers(shapely.Point(p)) for p in full)
    seen = CoverageMap(250.0)
    seen.seen[:, : seen.seen.shape[1] // 2] = True  # the western half of the world
    half = cover.sweep("a", (-200.0, 0.0), state.__class__(**{**state.__dict__, "coverage": seen.snapshot()}))
    assert half and all(p[0] > 0 for p in half)
    assert cover.sweep_time_s("a", state) > 0


def test_a_seen_aoi_gets_a_second_pass_across_the_first_and_is_discounted() -> None:
    m = square_mission()
    nav = Navigator.for_mission(m)
    cover = GridCoverage(m, nav, FOOTPRINT, overlap=0.5)
    seen = CoverageMap(250.0)
    seen.seen[:] = True
    state = prior_state(m, nav, (-200.0, 0.0))
    state = state.__class__(**{**state.__dict__, "coverage": seen.snapshot()})
    assert cover.revisit_factor("a") == 1.0
    second = cover.sweep("a", (-60.0, -50.0), state)
    assert len(second) >= 2
    assert cover.revisit_factor("a") == 0.5
    first_leg = np.subtract(second[1], second[0])
    assert abs(first_leg[1]) > abs(first_leg[0])  # the first pass ran along x (the long side), this one along y


def test_the_uav_standing_on_a_viewpoint_moves_on() -> None:
    m = square_mission()
    nav = Navigator.for_mission(m)
    cover = GridCoverage(m, nav, FOOTPRINT)
    p = tuple(cover.viewpoints("a")[0])
    state = prior_state(m, nav, p)
    tour = cover.sweep("a", p, state)
    assert tour and all(math.dist(q, p) > cover.visit_m for q in tour)


# ---------------------------------------------------------------- oracle bound
def test_reach_along_stops_at_the_first_point_within_reach() -> None:
    flown, p = reach_along([(0.0, 0.0), (100.0, 0.0)], (60.0, 0.0), 25.0)
    assert flown == pytest.approx(35.0) and p == pytest.approx((35.0, 0.0))
    assert reach_along([(0.0, 0.0), (1.0, 0.0)], (10.0, 0.0), 25.0) == (0.0, (0.0, 0.0))


def test_oracle_times_take_the_best_order() -> None:
    nav = Navigator([], 5.0)
    times = oracle_search_times((0.0, 0.0), [(100.0, 0.0), (-30.0, 0.0)], nav, 10.0, 10.0)
    assert times[0] == pytest.approx(2.0)  # the near one, 20 m
    assert times[1] == pytest.approx((20.0 + 110.0) / 10.0)  # then from (-20, 0) to within reach of (100, 0)


# ---------------------------------------------------------------- plans on random layouts
@st.composite
def layouts(draw: st.DrawFn) -> Mission:
    aois, kozs = [], []
    for i in range(draw(st.integers(1, 4))):
        cx, cy, w, h = (draw(st.floats(-180, 180)), draw(st.floats(-180, 180)), draw(st.floats(30, 120)),
                        draw(st.floats(30, 120)))
        aois.append(AOI(id=f"a{i}", polygon=[(cx - w / 2, cy - h / 2), (cx + w / 2, cy - h / 2),
                                             (cx + w / 2, cy + h / 2), (cx - w / 2, cy + h / 2)],
                        priors={"e": draw(st.floats(0.05, 0.9)) / 4}))
    for j in range(draw(st.integers(0, 4))):
        cx, cy, w, h = (draw(st.floats(-180, 180)), draw(st.floats(-180, 180)), draw(st.floats(5, 60)),
                        draw(st.floats(5, 60)))
        kozs.append(KOZ(id=f"k{j}", polygon=[(cx - w / 2, cy - h / 2), (cx + w / 2, cy - h / 2),
                                             (cx + w / 2, cy + h / 2), (cx - w / 2, cy + h / 2)]))
    m = Mission(start=Start(x=-240, y=-240, z=30), eois=[EOI(id="e", description="a red sedan")], aois=aois,
                kozs=kozs)
    nav = Navigator.for_mission(m)
    assume(nav.is_free((-240.0, -240.0)))
    return m


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(m=layouts(), name=st.sampled_from(["snac", "optimised-lawnmower", "belief-greedy"]))
def test_no_waypoint_or_leg_enters_an_inflated_koz(m: Mission, name: str) -> None:
    nav = Navigator.for_mission(m)
    ctx = PlannerContext(m, nav, 40.0, 0, {"time_limit_s": 0.2}, FOOTPRINT)
    plan = planners().create(name, ctx).plan(prior_state(m, nav, (-240.0, -240.0)))
    pts = [(-240.0, -240.0), *(w[:2] for w in plan.waypoints)]
    for p in pts:
        assert nav.is_free(p), f"waypoint {p} is inside an inflated KOZ"
    for a, b in zip(pts, pts[1:]):
        assert nav.segment_free(a, b) or LineString([a, b]).length < 1e-6, f"leg {a} -> {b} crosses a KOZ"


def test_the_model_sees_travel_around_kozs_and_beliefs() -> None:
    m = Mission(start=Start(x=0, y=0, z=30), eois=[EOI(id="e", description="a red sedan")],
                aois=[AOI(id="near", polygon=[(-100, -20), (-60, -20), (-60, 20), (-100, 20)], priors={"e": 0.1}),
                      AOI(id="far", polygon=[(150, -20), (190, -20), (190, 20), (150, 20)], priors={"e": 0.8})],
                kozs=[KOZ(id="wall", polygon=[(40, -60), (50, -60), (50, 60), (40, 60)])])
    nav = Navigator.for_mission(m)
    travel = AOITravel(m, nav)
    cover = GridCoverage(m, nav, FOOTPRINT)
    p = build_problem(prior_state(m, nav, (0.0, 0.0)), travel, cover)
    assert p.aoi_ids == ("near", "far")
    straight = math.dist(travel.entries["near"], travel.entries["far"]) / 10.0
    assert p.travel_s[1][2] > straight  # around the wall
    res = OptimisedSelection(travel, cover, "cpsat", 2.0).solve(p)
    assert p.aoi_ids[res.route[0][0]] == "far"  # 8x the belief outweighs the detour


def test_a_reported_eoi_weighs_on_the_selection_only_through_its_residual() -> None:
    """Reported EOIs leave the selection (their AOIs are worth nothing), unless the state carries the world
    model's residual: then each AOI weighs its residual chance of holding the EOI."""
    from dataclasses import replace

    from worldmodel.reports import Report

    m = Mission(start=Start(x=0, y=0, z=30), eois=[EOI(id="e", description="a red sedan")],
                aois=[AOI(id="near", polygon=[(-100, -20), (-60, -20), (-60, 20), (-100, 20)], priors={"e": 0.3}),
                      AOI(id="far", polygon=[(150, -20), (190, -20), (190, 20), (150, 20)], priors={"e": 0.6})])
    nav = Navigator.for_mission(m)
    travel, cover = AOITravel(m, nav), GridCoverage(m, nav, FOOTPRINT)
    reported = replace(prior_state(m, nav, (0.0, 0.0)), reports=(Report("e", 1, 170.0, 0.0, 0.9, 10.0, 0.8, "online"),))
    assert build_problem(reported, travel, cover).aoi_ids == ()
    p = build_problem(replace(reported, residual={"e": {"near": 0.15}}), travel, cover)
    assert p.aoi_ids == ("near",) and p.mass == pytest.approx((0.15,))


def test_the_readme_states_the_model_of_the_module_docstring() -> None:
    """The README's equations are the module's (one statement of the model, copied verbatim)."""
    from pathlib import Path

    import snac.selection

    doc = snac.selection.__doc__ or ""
    start = doc.index("    data    H")
    block = "\n".join(line[4:] for line in doc[start:doc.index("\n\n", start)].splitlines())
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    assert block in readme
