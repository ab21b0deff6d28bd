"""Bad-input cases of the scenario format `neusis-scenario/1`, through the public API.

Every invalid input must raise `mission.ScenarioError` naming the exact field path and saying what was
wrong; `str(err)` is one line, "source: field: message".
"""

from __future__ import annotations

import copy
import json
import math
from typing import Any, Callable

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPoint, Point

import mission
from mission import ScenarioError

WORLD_SEED = 7  # the seed of the generated world used by the building / generated-id cases


# --------------------------------------------------------------------------------------------- helpers

def base_scenario() -> dict[str, Any]:
    """A small valid scenario: bare ground (no generated layout), two EOIs, two AOIs, one KOZ, two cars."""
    return {
        "format": "neusis-scenario/1",
        "mission": {
            "time_limit_s": 300.0,
            "start": {"x": -200.0, "y": -200.0, "z": 0.0, "yaw": 0.0},
            "altitude_m": 30.0,
            "eois": [
                {"id": "eoi1", "description": "a red SUV"},
                {"id": "eoi2", "description": "a white sedan"},
            ],
            "aois": [
                {"id": "aoi1", "polygon": [[-100.0, -100.0], [0.0, -100.0], [0.0, 0.0], [-100.0, 0.0]],
                 "priors": {"eoi1": 0.6, "eoi2": 0.3}},
                {"id": "aoi2", "polygon": [[50.0, 50.0], [150.0, 50.0], [150.0, 150.0], [50.0, 150.0]],
                 "priors": {"eoi1": 0.4, "eoi2": 0.7}},
            ],
            "kozs": [
                {"id": "koz1", "polygon": [[10.0, -50.0], [40.0, -50.0], [40.0, -20.0], [10.0, -20.0]]},
            ],
        },
        "world": {
            "seed": WORLD_SEED,
            "size_m": 500.0,
            "weather": "clear",
            "time_of_day": "day",
            "generate": False,
            "cars": [
                {"id": "car1", "type": "suv", "color": "red", "x": -50.0, "y": -50.0, "yaw": 0.0},
                {"id": "car2", "type": "sedan", "color": "white", "x": 100.0, "y": 100.0, "yaw": 1.0},
            ],
        },
        "truth": {"eoi1": "car1", "eoi2": "car2"},
    }


@pytest.fixture
def base() -> dict[str, Any]:
    return base_scenario()


@pytest.fixture(scope="module")
def layout() -> mission.Layout:
    return mission.generate_layout(WORLD_SEED, 500.0)


def expect_error(data: Any, field: str, phrase: str, *, only: bool = True,
                 source: str | None = "scenario.json") -> ScenarioError:
    """parse_scenario(data) must fail on `field` with a message containing `phrase`."""
    with pytest.raises(ScenarioError) as info:
        mission.parse_scenario(data, source=source)
    err = info.value
    assert err.field == field, f"field {err.field!r} != {field!r} (message: {err.message!r})"
    assert phrase.lower() in err.message.lower(), f"{phrase!r} not in {err.message!r}"
    if only:
        assert err.more == 0, f"expected a single problem, got {err.more} more: {err}"
    text = str(err)
    assert "\n" not in text
    prefix = f"{source}: " if source else ""
    assert text.startswith(f"{prefix}{field}: {err.message}")
    return err


def modified(data: dict[str, Any], change: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    out = copy.deepcopy(data)
    change(out)
    return out


def free_car_spot(layout: mission.Layout) -> tuple[float, float, float]:
    """A free parking slot well inside the world, where an explicit car is legal."""
    for s in layout.free_slots:
        if max(abs(s.x), abs(s.y)) < 200:
            return s.x, s.y, s.yaw
    raise AssertionError("layout has no free slot inside the world")


# --------------------------------------------------------------------------------------------- valid input

def test_base_scenario_is_valid(base):
    scenario = mission.parse_scenario(base)
    assert scenario.format == mission.FORMAT
    assert [a.id for a in scenario.mission.aois] == ["aoi1", "aoi2"]
    assert scenario.truth == {"eoi1": "car1", "eoi2": "car2"}


def test_load_valid_file(base, tmp_path):
    path = tmp_path / "ok.json"
    path.write_text(json.dumps(base), encoding="utf-8")
    assert mission.load_scenario(path) == mission.parse_scenario(base)


def test_generated_scenario_is_valid_and_round_trips(tmp_path):
    scenario = mission.generate_scenario(mission.GeneratorRequest(seed=50000))
    text = mission.scenario_json(scenario)
    again = mission.parse_scenario(json.loads(text))
    assert again == scenario
    assert mission.scenario_json(again) == text
    path = tmp_path / "gen.json"
    mission.save_scenario(scenario, path)
    assert path.read_text(encoding="utf-8") == text
    assert mission.load_scenario(path) == scenario


def test_generation_is_deterministic_and_seed_dependent():
    a = mission.scenario_json(mission.generate_scenario(mission.GeneratorRequest(seed=50000)))
    b = mission.scenario_json(mission.generate_scenario(mission.GeneratorRequest(seed=50000)))
    c = mission.scenario_json(mission.generate_scenario(mission.GeneratorRequest(seed=50001)))
    assert a.encode() == b.encode()
    assert c != a


# --------------------------------------------------------------------------------------------- JSON / file

def test_malformed_json_file(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{\n  "format": "neusis-scenario/1",\n  "mission": {,\n  "world": {}\n}\n', encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        mission.load_scenario(path)
    err = info.value
    assert err.field == "(root)"
    assert "malformed JSON" in err.message
    assert "line 3" in err.message
    assert str(err).startswith(f"{path}: (root): malformed JSON")
    assert "\n" not in str(err)


def test_truncated_json_file(tmp_path):
    path = tmp_path / "truncated.json"
    path.write_text(json.dumps(base_scenario(), indent=2)[:-40], encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        mission.load_scenario(path)
    assert info.value.field == "(root)"
    assert "malformed JSON at line" in info.value.message


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError) as info:
        mission.load_scenario(tmp_path / "nope.json")
    assert info.value.field == "(file)"
    assert "cannot read" in info.value.message


def test_load_reports_source_path(base, tmp_path):
    path = tmp_path / "bad.json"
    base["mission"]["bogus"] = 1
    path.write_text(json.dumps(base), encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        mission.load_scenario(path)
    assert info.value.source == str(path)
    assert str(info.value) == f"{path}: mission.bogus: unknown field"


def test_error_without_source_has_no_prefix(base):
    base["zzz"] = True
    err = expect_error(base, "zzz", "unknown field", source=None)
    assert str(err) == "zzz: unknown field"


def test_several_problems_still_one_line(base):
    base["mission"]["start"]["x"] = 999.0               # start outside the world
    base["mission"]["aois"][0]["priors"]["eoi7"] = 0.5  # unknown EOI
    err = expect_error(base, "mission.start", "outside the world", only=False)
    assert err.more == 1
    assert str(err).endswith("(and 1 more error)")
    assert "\n" not in str(err)


# --------------------------------------------------------------------------------------------- format

@pytest.mark.parametrize("fmt", ["neusis-scenario/2", "neusis-scenario", "", "NEUSIS-SCENARIO/1"])
def test_wrong_format_string(base, fmt):
    base["format"] = fmt
    expect_error(base, "format", "unsupported format")


def test_format_of_wrong_type(base):
    base["format"] = 1
    expect_error(base, "format", "unsupported format")


# --------------------------------------------------------------------------------------------- unknown keys

@pytest.mark.parametrize("path, key", [
    ((), "extra"),
    (("mission",), "deadline"),
    (("mission", "start"), "pitch"),
    (("mission", "eois", 0), "name"),
    (("mission", "aois", 0), "bogus"),
    (("mission", "aois", 1), "weight"),
    (("mission", "kozs", 0), "height"),
    (("world",), "gravity"),
    (("world", "cars", 0), "colour"),
    (("world", "cars", 1), "speed"),
])
def test_unknown_key(base, path, key):
    node = base
    for part in path:
        node = node[part]
    node[key] = "x"
    expected = ""
    for part in path:
        expected += f"[{part}]" if isinstance(part, int) else ("." if expected else "") + part
    expected += ("." if expected else "") + key
    err = expect_error(base, expected, "unknown field")
    assert err.field.endswith(key)


# --------------------------------------------------------------------------------------------- polygons

BOW_TIE = [[0.0, 0.0], [40.0, 40.0], [40.0, 0.0], [0.0, 40.0]]            # symmetric: lobes of equal area
LOPSIDED_BOW_TIE = [[0.0, 0.0], [40.0, 40.0], [40.0, 0.0], [0.0, 10.0]]  # lobes of different area


def _set_polygon(data: dict[str, Any], kind: str, index: int, ring: list[list[float]]) -> None:
    data["mission"][kind][index]["polygon"] = ring


@pytest.mark.parametrize("kind, index", [("aois", 0), ("aois", 1), ("kozs", 0)])
def test_lopsided_bow_tie_is_self_intersecting(base, kind, index):
    _set_polygon(base, kind, index, LOPSIDED_BOW_TIE)
    expect_error(base, f"mission.{kind}[{index}].polygon", "self-intersecting")


@pytest.mark.parametrize("kind, index", [("aois", 0), ("kozs", 0)])
def test_bow_tie_is_self_intersecting(base, kind, index):
    # A bow-tie's signed lobes cancel, so its shoelace area is 0; it must still be called self-intersecting,
    # not "collinear or repeated vertices".
    _set_polygon(base, kind, index, BOW_TIE)
    expect_error(base, f"mission.{kind}[{index}].polygon", "self-intersecting")


@pytest.mark.parametrize("kind, index", [("aois", 1), ("kozs", 0)])
def test_figure_eight_with_more_vertices_is_self_intersecting(base, kind, index):
    ring = [[0.0, 0.0], [30.0, 0.0], [30.0, 30.0], [60.0, 30.0], [60.0, 80.0], [0.0, 80.0], [0.0, 60.0],
            [90.0, 10.0]]
    _set_polygon(base, kind, index, ring)
    expect_error(base, f"mission.{kind}[{index}].polygon", "self-intersecting")


@pytest.mark.parametrize("kind, index", [("aois", 0), ("kozs", 0)])
@pytest.mark.parametrize("ring", [
    [[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]],
    [[0.0, 0.0], [10.0, 10.0], [20.0, 20.0], [30.0, 30.0]],
    [[-50.0, 5.0], [0.0, 5.0], [50.0, 5.0], [0.0, 5.0]],
], ids=["collinear-3", "collinear-diagonal-4", "collinear-back-and-forth"])
def test_collinear_polygon_is_degenerate(base, kind, index, ring):
    _set_polygon(base, kind, index, ring)
    expect_error(base, f"mission.{kind}[{index}].polygon", "degenerate polygon")


@pytest.mark.parametrize("kind, index", [("aois", 0), ("kozs", 0)])
def test_tiny_polygon_is_degenerate(base, kind, index):
    _set_polygon(base, kind, index, [[0.0, 0.0], [0.5, 0.0], [0.5, 0.5], [0.0, 0.5]])  # 0.25 m^2
    expect_error(base, f"mission.{kind}[{index}].polygon", "degenerate polygon: area")


@pytest.mark.parametrize("kind, index", [("aois", 0), ("kozs", 0)])
@pytest.mark.parametrize("ring, distinct", [
    ([[10.0, 10.0], [10.0, 10.0], [10.0, 10.0]], 1),
    ([[10.0, 10.0], [20.0, 20.0], [10.0, 10.0], [20.0, 20.0]], 2),
    ([[0.0, 0.0], [0.0, 0.0], [30.0, 30.0]], 2),
], ids=["one-point", "two-points-twice", "two-points-three-vertices"])
def test_repeated_points_polygon_is_degenerate(base, kind, index, ring, distinct):
    _set_polygon(base, kind, index, ring)
    noun = "vertex" if distinct == 1 else "vertices"
    expect_error(base, f"mission.{kind}[{index}].polygon", f"{distinct} distinct {noun},")


@pytest.mark.parametrize("kind, index", [("aois", 0), ("aois", 1), ("kozs", 0)])
@pytest.mark.parametrize("ring", [[], [[0.0, 0.0]], [[0.0, 0.0], [10.0, 10.0]]], ids=["0", "1", "2"])
def test_polygon_with_fewer_than_three_points(base, kind, index, ring):
    _set_polygon(base, kind, index, ring)
    expect_error(base, f"mission.{kind}[{index}].polygon", "at least 3")


def test_closed_ring_and_clockwise_polygons_are_accepted(base):
    base["mission"]["aois"][0]["polygon"] = [[-100.0, -100.0], [0.0, -100.0], [0.0, 0.0], [-100.0, 0.0],
                                             [-100.0, -100.0]]
    base["mission"]["aois"][1]["polygon"] = [[50.0, 50.0], [50.0, 150.0], [150.0, 150.0], [150.0, 50.0]]
    mission.parse_scenario(base)


# --------------------------------------------------------------------------------------------- world bounds

@pytest.mark.parametrize("ring", [
    [[200.0, 200.0], [300.0, 200.0], [300.0, 300.0], [200.0, 300.0]],     # partly outside
    [[260.0, 0.0], [300.0, 0.0], [300.0, 40.0], [260.0, 40.0]],           # wholly outside
    [[-251.0, -10.0], [0.0, -10.0], [0.0, 10.0], [-251.0, 10.0]],         # 1 m over the edge
])
def test_aoi_outside_world(base, ring):
    base["mission"]["aois"][1]["polygon"] = ring
    expect_error(base, "mission.aois[1].polygon", "outside the world [-250, 250] m")


def test_aoi_on_world_edge_is_accepted(base):
    base["mission"]["aois"][1]["polygon"] = [[150.0, 150.0], [250.0, 150.0], [250.0, 250.0], [150.0, 250.0]]
    mission.parse_scenario(base)


def test_aoi_inside_bigger_world_is_accepted(base):
    base["mission"]["aois"][1]["polygon"] = [[200.0, 200.0], [300.0, 200.0], [300.0, 300.0], [200.0, 300.0]]
    base["world"]["size_m"] = 1000.0
    mission.parse_scenario(base)


@pytest.mark.parametrize("x, y", [(260.0, 0.0), (0.0, -250.5), (-1000.0, 1000.0)])
def test_start_outside_world(base, x, y):
    base["mission"]["start"].update(x=x, y=y)
    expect_error(base, "mission.start", "outside the world [-250, 250] m")


def test_start_on_world_edge_is_accepted(base):
    base["mission"]["start"].update(x=250.0, y=-250.0)
    mission.parse_scenario(base)


# --------------------------------------------------------------------------------------------- priors

@pytest.mark.parametrize("value, phrase", [
    (-0.1, "greater than or equal to 0"),
    (-5, "greater than or equal to 0"),
    (1.01, "less than or equal to 1"),
    (2, "less than or equal to 1"),
])
def test_prior_outside_unit_interval(base, value, phrase):
    base["mission"]["aois"][0]["priors"]["eoi1"] = value
    expect_error(base, "mission.aois[0].priors.eoi1", phrase)


def test_prior_outside_unit_interval_second_aoi(base):
    base["mission"]["aois"][1]["priors"]["eoi2"] = 1.5
    expect_error(base, "mission.aois[1].priors.eoi2", "less than or equal to 1")


@pytest.mark.parametrize("value", [0, 0.0, 1, 1.0])
def test_prior_on_interval_ends_is_accepted(base, value):
    base["mission"]["aois"][0]["priors"]["eoi1"] = value
    mission.parse_scenario(base)


def test_prior_naming_unknown_eoi(base):
    base["mission"]["aois"][1]["priors"]["eoi9"] = 0.2
    err = expect_error(base, "mission.aois[1].priors.eoi9", "unknown EOI 'eoi9'")
    assert "eoi1" in err.message and "eoi2" in err.message  # lists the EOIs there are


# --------------------------------------------------------------------------------------------- truth

def test_truth_car_does_not_exist(base):
    base["truth"]["eoi1"] = "car99"
    expect_error(base, "truth.eoi1", "car 'car99' does not exist")


def test_truth_naming_unknown_eoi(base):
    base["truth"]["eoi9"] = "car1"
    expect_error(base, "truth.eoi9", "unknown EOI 'eoi9'")


def test_truth_may_name_generated_car(base, layout):
    base["world"].update(generate=True, cars=[])
    base["truth"] = {"eoi1": layout.cars[0].id}
    mission.parse_scenario(base)


def test_truth_naming_generated_car_without_generation(base, layout):
    base["truth"]["eoi2"] = layout.cars[0].id  # "c001" exists only in a generated world
    expect_error(base, "truth.eoi2", f"car '{layout.cars[0].id}' does not exist")


# --------------------------------------------------------------------------------------------- cars

def _generated_world_with_cars(data: dict[str, Any], cars: list[dict[str, Any]]) -> None:
    data["world"].update(generate=True, cars=cars)
    data["truth"] = {"eoi1": cars[0]["id"]} if cars else {}


def test_explicit_car_on_free_slot_of_generated_world_is_accepted(base, layout):
    x, y, yaw = free_car_spot(layout)
    _generated_world_with_cars(base, [{"id": "mine", "type": "suv", "color": "red", "x": x, "y": y, "yaw": yaw}])
    mission.parse_scenario(base)


@pytest.mark.parametrize("car_type", ["sedan", "suv"])
def test_explicit_car_inside_building(base, layout, car_type):
    house = next(h for h in layout.houses if max(abs(h.box.cx), abs(h.box.cy)) < 200)
    x, y, yaw = free_car_spot(layout)
    _generated_world_with_cars(base, [
        {"id": "ok", "type": "sedan", "color": "blue", "x": x, "y": y, "yaw": yaw},
        {"id": "inhouse", "type": car_type, "color": "red", "x": house.box.cx, "y": house.box.cy, "yaw": 0.0},
    ])
    err = expect_error(base, "world.cars[1]", "inside building")
    assert house.id in err.message and "'inhouse'" in err.message


@pytest.mark.parametrize("x, y", [(300.0, 0.0), (0.0, -260.0), (249.0, 0.0), (1e6, 1e6)])
def test_car_off_the_ground(base, x, y):
    # (249, 0): the centre is inside the world but the footprint is not.
    base["world"]["cars"][1].update(x=x, y=y, yaw=0.0)
    expect_error(base, "world.cars[1]", "off the ground")


def test_car_off_the_ground_in_generated_world(base, layout):
    _generated_world_with_cars(base, [{"id": "far", "type": "suv", "color": "red", "x": 400.0, "y": 0.0}])
    expect_error(base, "world.cars[0]", "off the ground")


@pytest.mark.parametrize("dx, dy, yaw", [(0.0, 0.0, 0.0), (2.0, 0.5, 0.0), (0.0, 1.5, 0.0), (3.0, 0.0, 1.57)])
def test_overlapping_explicit_cars(base, dx, dy, yaw):
    c1 = base["world"]["cars"][0]
    base["world"]["cars"][1].update(x=c1["x"] + dx, y=c1["y"] + dy, yaw=yaw)
    expect_error(base, "world.cars[1]", "overlaps car 'car1'")


def test_cars_close_but_apart_are_accepted(base):
    c1 = base["world"]["cars"][0]
    base["world"]["cars"][1].update(x=c1["x"], y=c1["y"] + 2.5, yaw=0.0)  # widths 1.98 and 1.84: a gap
    mission.parse_scenario(base)


def test_third_car_overlapping_the_first(base):
    base["world"]["cars"].append({"id": "car3", "type": "sedan", "color": "black", "x": -50.0, "y": -49.0})
    expect_error(base, "world.cars[2]", "overlaps car 'car1'")


# --------------------------------------------------------------------------------------------- duplicate ids

def test_duplicate_eoi_id(base):
    base["mission"]["eois"][1]["id"] = "eoi1"
    for a in base["mission"]["aois"]:
        a["priors"].pop("eoi2")
    base["truth"].pop("eoi2")
    expect_error(base, "mission.eois[1].id", "duplicate id 'eoi1'")


def test_duplicate_aoi_id(base):
    base["mission"]["aois"][1]["id"] = "aoi1"
    expect_error(base, "mission.aois[1].id", "duplicate id 'aoi1'")


def test_duplicate_koz_id(base):
    base["mission"]["kozs"].append({"id": "koz1", "polygon": [[-200.0, 100.0], [-150.0, 100.0],
                                                              [-150.0, 150.0], [-200.0, 150.0]]})
    expect_error(base, "mission.kozs[1].id", "duplicate id 'koz1'")


def test_duplicate_car_id(base):
    base["world"]["cars"][1]["id"] = "car1"
    base["truth"]["eoi2"] = "car1"
    expect_error(base, "world.cars[1].id", "duplicate id 'car1'")


def test_duplicate_id_reported_on_the_later_entry(base):
    base["mission"]["aois"].append({"id": "aoi2", "polygon": [[-200.0, 100.0], [-150.0, 100.0],
                                                              [-150.0, 150.0], [-200.0, 150.0]]})
    expect_error(base, "mission.aois[2].id", "duplicate id 'aoi2'")


def test_explicit_car_id_equal_to_generated_car_id(base, layout):
    assert layout.cars[0].id == "c001"
    x, y, yaw = free_car_spot(layout)
    _generated_world_with_cars(base, [{"id": "c001", "type": "suv", "color": "red", "x": x, "y": y, "yaw": yaw}])
    err = expect_error(base, "world.cars[0].id", "duplicate id 'c001'")
    assert "generated car" in err.message


def test_generated_car_id_is_free_without_generation(base):
    base["world"]["cars"][0]["id"] = "c001"
    base["truth"]["eoi1"] = "c001"
    mission.parse_scenario(base)


# --------------------------------------------------------------------------------------------- descriptions

@pytest.mark.parametrize("description", ["a vehicle", "a car", "the one"])
def test_description_naming_no_car_attribute(base, description):
    base["mission"]["eois"][0]["description"] = description
    err = expect_error(base, "mission.eois[0].description", "names no colour")
    assert description in err.message


@pytest.mark.parametrize("description, word", [
    ("something shiny", "shiny"), ("the carred one", "carred"), ("a redish sedans", "redish"),
    ("a dark-coloured hatchback", "hatchback"), ("the one parked near the gray house", "parked"),
    ("a purple sedan", "purple"), ("a silver 4x4 towing a trailer", "towing"),
])
def test_description_with_an_unknown_word(base, description, word):
    """A word the vocabulary does not know is an error naming it, never dropped ("a purple sedan" is no "sedan")."""
    base["mission"]["eois"][0]["description"] = description
    err = expect_error(base, "mission.eois[0].description", "unknown word")
    assert f"'{word}'" in err.message and description in err.message


@pytest.mark.parametrize("description, phrase", [("a red and white car", "can never match"),
                                                  ("a red or not red car", "matches every car")])
def test_description_that_selects_nothing_or_everything(base, description, phrase):
    base["mission"]["eois"][0]["description"] = description
    expect_error(base, "mission.eois[0].description", phrase)


def test_description_of_second_eoi(base):
    base["mission"]["eois"][1]["description"] = "a thing"
    expect_error(base, "mission.eois[1].description", "unknown word")


@pytest.mark.parametrize("description", ["a grey saloon", "a sport utility vehicle", "a red SUV", "A Red Suv",
                                         "a navy crossover", "a dark-coloured sedan", "the silver 4x4",
                                         "a light blue sedan", "a car that is not dark"])
def test_description_naming_an_attribute_is_accepted(base, description):
    base["mission"]["eois"][0]["description"] = description
    assert mission.parse_scenario(base).mission.eois[0].description == description


def test_empty_description(base):
    base["mission"]["eois"][0]["description"] = ""
    expect_error(base, "mission.eois[0].description", "at least 1 character")


# --------------------------------------------------------------------------------------------- hypothesis

coord = st.floats(min_value=-250.0, max_value=250.0, allow_nan=False, allow_infinity=False)
points = st.lists(st.tuples(coord, coord), min_size=3, max_size=12)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(points)
def test_convex_polygons_inside_world_are_accepted(pts):
    hull = MultiPoint(pts).convex_hull
    assume(hull.geom_type == "Polygon" and hull.area > 1.0)
    ring = [[float(x), float(y)] for x, y in hull.exterior.coords[:-1]]
    data = base_scenario()
    start = data["mission"]["start"]
    assume(not hull.buffer(1e-6).covers(Point(start["x"], start["y"])))  # a KOZ may not hold the start
    data["mission"]["aois"][0]["polygon"] = ring
    data["mission"]["kozs"][0]["polygon"] = ring
    scenario = mission.parse_scenario(data)
    assert [list(p) for p in scenario.mission.aois[0].polygon] == ring


def _convex_quad(pts: list[tuple[float, float]]) -> list[list[float]]:
    hull = MultiPoint(pts).convex_hull
    assume(hull.geom_type == "Polygon" and hull.area > 1.0)
    ring = [[float(x), float(y)] for x, y in hull.exterior.coords[:-1]]
    assume(len(ring) == 4)
    return ring


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(st.lists(st.tuples(coord, coord), min_size=4, max_size=6), st.integers(0, 3), st.sampled_from(["aois", "kozs"]))
def test_convex_quad_with_two_vertices_swapped_is_rejected(pts, i, kind):
    ring = _convex_quad(pts)
    j = (i + 1) % 4
    ring[i], ring[j] = ring[j], ring[i]  # swapping neighbours makes two opposite edges cross
    data = base_scenario()
    data["mission"][kind][0]["polygon"] = ring
    with pytest.raises(ScenarioError) as info:
        mission.parse_scenario(data)
    assert info.value.field == f"mission.{kind}[0].polygon"
    # The symmetric bow-tie case (lobes of equal area) is also reported, as "degenerate"; see
    # test_bow_tie_is_self_intersecting for the message it should have.
    assert "self-intersecting" in info.value.message or "degenerate polygon" in info.value.message


@settings(max_examples=60, deadline=None)
@given(st.floats(min_value=1.5, max_value=200.0), st.floats(min_value=1.5, max_value=200.0),
       st.floats(min_value=0.0, max_value=2 * math.pi))
def test_rotated_rectangles_inside_world_are_accepted(w, h, angle):
    c, s = math.cos(angle), math.sin(angle)
    ring = [[x * c - y * s, x * s + y * c] for x, y in ((w / 2, h / 2), (-w / 2, h / 2), (-w / 2, -h / 2), (w / 2, -h / 2))]
    data = base_scenario()
    data["mission"]["aois"][1]["polygon"] = ring
    mission.parse_scenario(data)


# --------------------------------------------------------------------------------------------- non-finite numbers
# Python's json module reads the non-standard literals NaN / Infinity, so a scenario file can hold them.

def _load_text(tmp_path, data: dict[str, Any]) -> ScenarioError:
    path = tmp_path / "nonfinite.json"
    path.write_text(json.dumps(data), encoding="utf-8")  # writes NaN / Infinity literals
    with pytest.raises(ScenarioError) as info:
        mission.load_scenario(path)
    assert "\n" not in str(info.value)
    return info.value


@pytest.mark.parametrize("kind", ["aois", "kozs"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_polygon_with_non_finite_coordinate(base, tmp_path, kind, value):
    base["mission"][kind][0]["polygon"][1][0] = value
    err = _load_text(tmp_path, base)
    assert err.field == f"mission.{kind}[0].polygon[1][0]"
    assert "finite number" in err.message


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_start_with_non_finite_coordinate(base, tmp_path, value):
    base["mission"]["start"]["x"] = value
    err = _load_text(tmp_path, base)
    assert err.field == "mission.start.x"
    assert "finite number" in err.message


@pytest.mark.parametrize("key", ["x", "y", "yaw"])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_car_with_non_finite_number(base, tmp_path, key, value):
    # Must be a ScenarioError on the car, never a crash inside shapely.
    base["world"]["cars"][0][key] = value
    err = _load_text(tmp_path, base)
    assert err.field.startswith("world.cars[0]")


def test_start_inside_a_building_is_rejected():
    layout = mission.generate_layout(7)
    house = layout.houses[0]
    data = base_scenario()
    data["world"].update(seed=7, generate=True)
    data["mission"]["start"].update(x=house.box.cx, y=house.box.cy, z=1.0)
    expect_error(data, "mission.start", "inside building")
    data["mission"]["start"].update(z=house.height + 5.0)  # hovering above the roof is fine
    mission.parse_scenario(data)


def test_start_inside_a_koz_is_rejected():
    data = base_scenario()
    data["mission"]["kozs"][0]["polygon"] = [[-210.0, -210.0], [-190.0, -210.0], [-190.0, -190.0], [-210.0, -190.0]]
    expect_error(data, "mission.start", "inside KOZ")


def test_a_world_may_name_its_environment_and_old_files_stay_as_they_were() -> None:
    s = mission.generate_scenario(mission.GeneratorRequest(seed=50000))
    text = mission.scenario_json(s)
    assert '"backend"' not in text  # a world without a backend is written as before the field existed
    data = json.loads(text)
    data["world"]["backend"] = {"name": "airsim", "options": {"host": "10.0.0.2", "port": 41451, "vehicle": "Drone1"}}
    there = mission.parse_scenario(data)
    assert there.world.backend is not None and there.world.backend.options["port"] == 41451
    assert mission.parse_scenario(json.loads(mission.scenario_json(there))) == there
    data["world"]["backend"] = {"name": "airsim", "hots": "x"}
    with pytest.raises(mission.ScenarioError, match="hots"):
        mission.parse_scenario(data)

