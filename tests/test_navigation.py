"""Navigation: visibility graph + A* around inflated KOZs, with property tests on random layouts."""

from __future__ import annotations

import logging
import math
import time

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon, box

from mission.generator import GeneratorRequest, generate_scenario
from snac import NavigationError, Navigator

MARGIN = 5.0
TOL = 1e-5
INTERIORS_MEET = "T********"


# ---------------------------------------------------------------- strategies
@st.composite
def rectangles(draw: st.DrawFn) -> Polygon:
    cx, cy = draw(st.floats(-60, 60)), draw(st.floats(-60, 60))
    w, h = draw(st.floats(2, 40)), draw(st.floats(2, 40))
    yaw = draw(st.sampled_from([0.0, math.pi / 2])) if draw(st.booleans()) else draw(st.floats(0, math.pi))
    c, s = math.cos(yaw), math.sin(yaw)
    pts = [(cx + c * x - s * y, cy + s * x + c * y) for x, y in ((w / 2, h / 2), (-w / 2, h / 2),
                                                                  (-w / 2, -h / 2), (w / 2, -h / 2))]
    return Polygon([(round(x, 3), round(y, 3)) for x, y in pts])


@st.composite
def convex_polygons(draw: st.DrawFn) -> Polygon:
    cx, cy = draw(st.floats(-60, 60)), draw(st.floats(-60, 60))
    n = draw(st.integers(3, 8))
    pts = [(cx + draw(st.floats(-20, 20)), cy + draw(st.floats(-20, 20))) for _ in range(n)]
    hull = shapely.convex_hull(shapely.multipoints(pts))
    assume(isinstance(hull, Polygon) and hull.area > 4.0)
    hull = Polygon([(round(x, 3), round(y, 3)) for x, y in hull.exterior.coords[:-1]])
    assume(hull.is_valid and hull.area > 4.0)
    return hull


layouts = st.lists(st.one_of(rectangles(), convex_polygons()), min_size=1, max_size=6)


@st.composite
def probe(draw: st.DrawFn, kozs: list[Polygon], nav: Navigator) -> tuple[float, float]:
    """A start or goal: anywhere, just outside the margin, inside the margin, or on a corner-grazing line."""
    kind = draw(st.sampled_from(["anywhere", "outside", "margin", "graze"]))
    if kind == "anywhere":
        return (draw(st.floats(-110, 110)), draw(st.floats(-110, 110)))
    koz = kozs[draw(st.integers(0, len(kozs) - 1))]
    t = draw(st.floats(0, 1))
    if kind in ("outside", "margin"):
        d = draw(st.floats(MARGIN + 0.01, MARGIN + 1.5)) if kind == "outside" else draw(st.floats(0.05, MARGIN - 0.05))
        q = koz.buffer(d, quad_segs=32).exterior.interpolate(t, normalized=True)
        return (q.x, q.y)
    # on the tangent line through a convex corner of the inflated obstacles, either side of it
    part = nav.inflated_parts[draw(st.integers(0, len(nav.inflated_parts) - 1))]
    c = np.asarray(part.exterior.coords)[:-1]
    k = draw(st.integers(0, len(c) - 1))
    u = c[(k + 1) % len(c)] - c[k - 1]
    u = u / (np.hypot(*u) or 1.0)
    a = draw(st.floats(-80, 80))
    return (float(c[k][0] + a * u[0]), float(c[k][1] + a * u[1]))


# ---------------------------------------------------------------- oracle checks
def free_components(nav: Navigator) -> list[Polygon]:
    """The connected parts of the free plane (a big box minus the inflated obstacles), independently."""
    free = box(-2000, -2000, 2000, 2000).difference(nav.inflated)
    return [g for g in getattr(free, "geoms", [free]) if isinstance(g, Polygon)]


def check_path(nav: Navigator, kozs: list[Polygon], s: tuple[float, float], g: tuple[float, float]) -> str:
    """Plan s -> g and check the result (or the error) against the geometry; returns what happened."""
    try:
        path = nav.path(s, g)
    except NavigationError as exc:
        msg = str(exc)
        if "inside" in msg:
            assert any(k.covers(Point(g)) for k in kozs), msg
            return "inside"
        comps = free_components(nav)
        g2 = nav.nearest_free(g)
        goal_comp = [c for c in comps if c.distance(Point(g2)) < 1e-6]
        reach = MARGIN - 1e-3 if not nav.is_free(s) else 1e-9
        assert not any(c.distance(Point(s)) < reach for c in goal_comp), msg
        return "unreachable"
    assert path[0] == s
    g2 = nav.nearest_free(g)
    assert math.dist(path[-1], g2) < 1e-9
    start_in_margin = not nav.is_free(s)
    start_in_koz = any(k.contains(Point(s)) for k in kozs)
    for i, (a, b) in enumerate(zip(path, path[1:])):
        seg = LineString([a, b]) if a != b else Point(a)
        if not start_in_koz:
            for k in kozs:
                assert not k.relate_pattern(seg, INTERIORS_MEET), f"segment {i} {a}->{b} enters a KOZ"
        if not (start_in_margin and i == 0):
            clearance = min(k.distance(seg) for k in kozs)
            assert clearance >= MARGIN - TOL, f"segment {i} {a}->{b} comes within {clearance:.4f} m of a KOZ"
    length = Navigator.length(path)
    straight = math.dist(s, g2)
    assert length >= straight - 1e-9
    exit_leg = math.dist(path[0], path[1]) if start_in_margin else 0.0
    assert length <= straight + 2 * exit_leg + sum(p.length for p in nav.inflated_parts) + 1e-6
    if nav.is_free(s) and nav.is_free(g) and nav.segment_free(s, g):
        assert path == [s, g]
    return "path"


# ---------------------------------------------------------------- property tests
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(data=st.data(), kozs=layouts)
def test_random_layouts_paths_avoid_kozs_and_keep_the_margin(data: st.DataObject, kozs: list[Polygon]) -> None:
    nav = Navigator([list(k.exterior.coords)[:-1] for k in kozs], margin_m=MARGIN)
    for _ in range(4):
        s = data.draw(probe(kozs, nav), label="start")
        g = data.draw(probe(kozs, nav), label="goal")
        if not any(k.covers(Point(s)) for k in kozs):
            check_path(nav, kozs, s, g)


@settings(max_examples=40, deadline=None)
@given(kozs=layouts, join=st.sampled_from(["mitre", "round"]), data=st.data())
def test_inflation_contains_the_true_margin(kozs: list[Polygon], join: str, data: st.DataObject) -> None:
    nav = Navigator([list(k.exterior.coords)[:-1] for k in kozs], margin_m=MARGIN, join=join)  # type: ignore[arg-type]
    exact = shapely.union_all([k.buffer(MARGIN - 1e-6, quad_segs=64) for k in kozs])
    assert exact.difference(nav.inflated).area < 1e-6
    s, g = data.draw(probe(kozs, nav)), data.draw(probe(kozs, nav))
    assume(not any(k.covers(Point(s)) for k in kozs))
    check_path(nav, kozs, s, g)


@settings(max_examples=40, deadline=None)
@given(gap=st.floats(0.0, 2 * MARGIN - 0.5), size=st.floats(30, 80), wall=st.floats(2, 10),
       cx=st.floats(-50, 50), cy=st.floats(-50, 50))
def test_an_enclosed_region_is_unreachable(gap: float, size: float, wall: float, cx: float, cy: float) -> None:
    """Four walls with gaps narrower than two margins enclose a region: unreachable from outside."""
    h = size / 2
    walls = [box(cx - h, cy - h, cx + h - gap, cy - h + wall), box(cx + h - wall, cy - h, cx + h, cy + h - gap),
             box(cx - h + gap, cy + h - wall, cx + h, cy + h), box(cx - h, cy - h + gap, cx - h + wall, cy + h)]
    nav = Navigator([list(w.exterior.coords)[:-1] for w in walls], margin_m=MARGIN)
    inside, outside = (cx, cy), (cx + size, cy + size)
    assume(nav.is_free(inside))
    with pytest.raises(NavigationError, match="unreachable"):
        nav.path(outside, inside)
    with pytest.raises(NavigationError, match="unreachable"):
        nav.path(inside, outside)
    # inside the enclosure the UAV can still move about
    other = (cx + 0.1, cy - 0.1)
    assume(nav.segment_free(inside, other))  # walls this thick can leave no free room inside at all
    assert nav.path(inside, other) == [inside, other]


@settings(max_examples=60, deadline=None)
@given(kozs=layouts, data=st.data())
def test_a_goal_inside_a_koz_raises(kozs: list[Polygon], data: st.DataObject) -> None:
    nav = Navigator([list(k.exterior.coords)[:-1] for k in kozs], margin_m=MARGIN,
                    koz_ids=[f"zone{i}" for i in range(len(kozs))])
    k = data.draw(st.integers(0, len(kozs) - 1))
    p = kozs[k].representative_point()
    with pytest.raises(NavigationError, match=r"inside zone\d"):
        nav.path((200.0, 200.0), (p.x, p.y))


@settings(max_examples=60, deadline=None)
@given(kozs=layouts, data=st.data())
def test_straight_line_when_nothing_is_in_the_way(kozs: list[Polygon], data: st.DataObject) -> None:
    nav = Navigator([list(k.exterior.coords)[:-1] for k in kozs], margin_m=MARGIN)
    y = data.draw(st.floats(-300, 300))
    x0, x1 = data.draw(st.floats(-300, 300)), data.draw(st.floats(-300, 300))
    seg = LineString([(x0, y), (x1, y)]) if x0 != x1 else Point(x0, y)
    assume(seg.distance(nav.inflated) > 1e-6)
    assert nav.path((x0, y), (x1, y)) == [(x0, y), (x1, y)]


# ---------------------------------------------------------------- examples
def test_detour_around_one_square_is_the_shortest() -> None:
    nav = Navigator([[(0, 0), (10, 0), (10, 10), (0, 10)]], margin_m=5.0)
    path = nav.path((-20, 5), (30, 5))
    assert path in ([(-20, 5), (-5, -5), (15, -5), (30, 5)], [(-20, 5), (-5, 15), (15, 15), (30, 5)])
    assert Navigator.length(path) == pytest.approx(2 * math.hypot(15, 10) + 20)


def test_touching_kozs_merge_into_one_obstacle() -> None:
    a, b = [(0, 0), (10, 0), (10, 10), (0, 10)], [(10, 0), (20, 0), (20, 10), (10, 10)]
    nav = Navigator([a, b], margin_m=2.0)
    assert len(nav.inflated_parts) == 1
    path = nav.path((10, -20), (10, 30))
    assert all(not Polygon(k).relate_pattern(LineString(path), INTERIORS_MEET) for k in (a, b))


def test_start_in_the_margin_leaves_it_first() -> None:
    nav = Navigator([[(0, 0), (10, 0), (10, 10), (0, 10)]], margin_m=5.0)
    path = nav.path((-2, 5), (30, 5))
    assert path[0] == (-2, 5)
    assert path[1][0] == pytest.approx(-5.05) and path[1][1] == pytest.approx(5.0)
    assert nav.is_free(path[1])


def test_goal_in_the_margin_is_moved_and_said(caplog: pytest.LogCaptureFixture) -> None:
    nav = Navigator([[(0, 0), (10, 0), (10, 10), (0, 10)]], margin_m=5.0)
    with caplog.at_level(logging.WARNING, logger="snac.navigation"):
        path = nav.path((-20, 5), (12, 5))
    assert path[-1] == nav.nearest_free((12, 5))
    assert path[-1][0] == pytest.approx(15.05)
    assert "moved" in caplog.text


def test_bounds_and_bad_input() -> None:
    nav = Navigator([[(0, 0), (10, 0), (10, 10), (0, 10)]], bounds=(-50, -50, 50, 50), koz_ids=["koz7"])
    with pytest.raises(NavigationError, match="outside the bounds"):
        nav.path((0, -20), (60, 0))
    with pytest.raises(NavigationError, match="inside koz7"):
        nav.path((0, -20), (5, 5))
    assert not nav.is_free((60, 0)) and not nav.is_free((5, 5)) and nav.is_free((20, 20))
    with pytest.raises(ValueError, match="margin_m"):
        Navigator([], margin_m=-1)
    with pytest.raises(ValueError, match="KOZ 0"):
        Navigator([[(0, 0), (1, 1), (2, 2)]])
    # a KOZ against the bounds leaves only the way round its other side
    wall = Navigator([[(-50, -5), (30, -5), (30, 5), (-50, 5)]], bounds=(-50, -50, 50, 50))
    path = wall.path((-40, -30), (-40, 30))
    assert all(-50 <= x <= 50 and -50 <= y <= 50 for x, y in path) and max(x for x, _ in path) >= 35
    cut = Navigator([[(-50, -5), (50, -5), (50, 5), (-50, 5)]], bounds=(-50, -50, 50, 50))
    with pytest.raises(NavigationError, match="unreachable"):
        cut.path((0, -30), (0, 30))


def test_no_kozs_is_a_straight_line() -> None:
    nav = Navigator([])
    assert nav.path((0, 0), (100, 50)) == [(0, 0), (100, 50)]
    assert nav.node_count == 0


@pytest.mark.parametrize("seed", range(50000, 50010))
def test_generated_scenarios_paths_to_every_aoi_centroid_avoid_kozs(seed: int) -> None:
    m = generate_scenario(GeneratorRequest(seed=seed)).mission
    nav = Navigator.for_mission(m, margin_m=MARGIN, bounds=(-250, -250, 250, 250))
    kozs = [Polygon(k.polygon) for k in m.kozs]
    start = (m.start.x, m.start.y)
    for aoi in m.aois:
        c = Polygon(aoi.polygon).centroid
        path = nav.path(start, (c.x, c.y))
        assert path[0] == start and path[-1] == (c.x, c.y)
        for a, b in zip(path, path[1:]):
            for k in kozs:
                assert k.distance(LineString([a, b])) >= MARGIN - TOL


def test_build_and_query_are_fast() -> None:
    """60 separate rectangles (240 vertices): a build well under a few seconds, queries in milliseconds."""
    rng = np.random.default_rng(1)
    rects: list[Polygon] = []
    while len(rects) < 60:
        x, y = rng.uniform(-230, 230, 2)
        w, h = rng.uniform(5, 20, 2)
        r = box(x, y, x + w, y + h)
        if all(r.distance(o) > 12 for o in rects):
            rects.append(r)
    t = time.perf_counter()
    nav = Navigator([list(r.exterior.coords)[:-1] for r in rects])
    build = time.perf_counter() - t
    assert nav.node_count == 240
    t = time.perf_counter()
    n = 0
    while n < 20:
        s, g = tuple(rng.uniform(-250, 250, 2)), tuple(rng.uniform(-250, 250, 2))
        if nav.is_free(s) and nav.is_free(g):
            nav.path(s, g)
            n += 1
    query = (time.perf_counter() - t) / n
    assert build < 5.0 and query < 0.25, (build, query)


def test_start_inside_a_koz_leaves_by_the_shortest_way(caplog: pytest.LogCaptureFixture) -> None:
    """After a disturbance the UAV may be inside a KOZ: it leaves straight to the nearest free point."""
    nav = Navigator([[(0, 0), (40, 0), (40, 10), (0, 10)]], margin_m=5.0, koz_ids=["koz1"])
    with caplog.at_level(logging.WARNING, logger="snac.navigation"):
        path = nav.path((20, 8), (20, 60))
    assert "inside koz1" in caplog.text
    assert path[1] == pytest.approx((20, 15.05)) and path[-1] == (20, 60) and len(path) == 3
