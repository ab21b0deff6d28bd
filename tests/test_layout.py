"""The procedural neighbourhood: no overlaps where the world has none, determinism, variety."""

from __future__ import annotations

import pytest
import shapely
from shapely.geometry import Point
from shapely.strtree import STRtree

from mission import generate_layout, named_attributes
from mission.layout import CAR_DIMENSIONS


@pytest.fixture(scope="module", params=[0, 7, 50000, 59999])
def layout(request):
    return generate_layout(request.param)


def test_houses_do_not_overlap_roads_or_each_other(layout):
    houses = [h.box.polygon() for h in layout.houses]
    roads = shapely.union_all([p.box.polygon() for p in layout.patches if p.kind == "road"])
    assert len(houses) > 100
    assert not any(h.intersects(roads) for h in houses)
    tree = STRtree(houses)
    for i, h in enumerate(houses):
        assert [int(j) for j in tree.query(h, predicate="overlaps")] == [], f"house {i} overlaps another"


def test_parked_cars_are_clear_of_houses_trunks_and_each_other(layout):
    assert 60 <= len(layout.cars) <= 400
    fps = [c.footprint() for c in layout.cars]
    for car, fp in zip(layout.cars, fps):
        assert layout.house_at(fp) is None, car
    trunks = [Point(t.x, t.y).buffer(t.trunk_radius) for t in layout.trees]
    trunk_index = STRtree(trunks)
    assert all(len(trunk_index.query(fp, predicate="intersects")) == 0 for fp in fps)
    index = STRtree(fps)
    for i, fp in enumerate(fps):
        assert {int(j) for j in index.query(fp, predicate="intersects")} == {i}


def test_every_type_and_colour_appears_somewhere():
    cars = [c for s in (1, 2, 3) for c in generate_layout(s).cars]
    assert {c.type for c in cars} == set(CAR_DIMENSIONS)
    assert len({c.color for c in cars}) == 8


def test_some_trees_overhang_parked_cars(layout):
    canopies = STRtree([Point(t.x, t.y).buffer(t.canopy_radius) for t in layout.trees])
    covered = sum(1 for c in layout.cars if len(canopies.query(c.footprint(), predicate="intersects")))
    assert covered >= 3, "occlusion by trees is part of the challenge"


def test_layout_is_a_function_of_the_seed():
    assert generate_layout(123) == generate_layout(123)
    assert generate_layout(123).houses != generate_layout(124).houses


@pytest.mark.parametrize("text,colors,types", [
    ("a red SUV", {"red"}, {"suv"}),
    ("A Grey Saloon", {"silver"}, {"sedan"}),
    ("the blue or green sport utility vehicle", {"blue", "green"}, {"suv"}),
    ("reddish thing", set(), set()),
    ("a redsuv", set(), set()),
])
def test_named_attributes(text, colors, types):
    a = named_attributes(text)
    assert (set(a.colors), set(a.types)) == (colors, types)


def test_a_seed_with_a_shallow_lot_generates():
    """Seed 50179 has a lot too shallow for a back-yard tree (it raised 'high - low < 0'); the tree now stands
    at the lot's back line and every other seed's layout is as before."""
    layout = generate_layout(50179)
    assert layout.houses and layout.trees
