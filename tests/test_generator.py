"""The scenario generator: counts, unambiguous EOIs, calibrated priors, distractors, KOZs, determinism."""

from __future__ import annotations

import subprocess
import sys

import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

from mission import (GeneratorRequest, generate_scenario, named_attributes, resolve_world, scenario_json,
                     scenario_problems)
from mission.compound import compound_forms
from mission.descriptions import parse_description
from mission.vocabulary import NEIGHBOUR_COLORS

SEEDS = [50000, 50001, 50002, 50003, 50004, 50005, 50006, 50007]


@pytest.fixture(scope="module", params=SEEDS)
def generated(request):
    scenario = generate_scenario(GeneratorRequest(seed=request.param))
    return scenario, resolve_world(scenario)


def _aois(scenario) -> list[Polygon]:
    return [Polygon(a.polygon) for a in scenario.mission.aois]


def test_counts_within_ranges(generated):
    scenario, world = generated
    m = scenario.mission
    assert 1 <= len(m.eois) <= 4 and 2 <= len(m.aois) <= 6 and 0 <= len(m.kozs) <= 4
    assert len(world.cars) >= 60, "a neighbourhood has dozens of parked cars"
    assert scenario_problems(scenario) == []


def test_every_eoi_is_unambiguous_within_the_aois(generated):
    scenario, world = generated
    union = shapely.union_all(_aois(scenario))
    for e in scenario.mission.eois:
        attrs = named_attributes(e.description)
        (color,), (car_type,) = attrs.colors, attrs.types
        matching = [c.id for c in world.cars
                    if c.color == color and c.type == car_type and c.footprint().intersects(union)]
        assert matching == [scenario.truth[e.id]], e.description


def test_truth_lies_in_an_aoi_with_a_positive_prior(generated):
    scenario, world = generated
    for e in scenario.mission.eois:
        car = world.car(scenario.truth[e.id])
        homes = [a for a in scenario.mission.aois if Polygon(a.polygon).contains(car.footprint())]
        assert homes and homes[0].priors.get(e.id, 0.0) > 0.0
        total = sum(a.priors.get(e.id, 0.0) for a in scenario.mission.aois)
        assert total == pytest.approx(1.0, abs=1e-9)


def test_distractors_outside_and_near_misses_inside(generated):
    scenario, world = generated
    union = shapely.union_all(_aois(scenario))
    explicit = {c.id for c in scenario.world.cars}
    for e in scenario.mission.eois:
        attrs = named_attributes(e.description)
        (color,), (car_type,) = attrs.colors, attrs.types
        twins = [c for c in world.cars if c.id in explicit and c.id != scenario.truth[e.id]
                 and (c.type, c.color) == (car_type, color)]
        assert twins and all(not c.footprint().intersects(union) for c in twins)
        near = {(car_type, n) for n in NEIGHBOUR_COLORS[color]} | {(t, color) for t in ("sedan", "suv") if t != car_type}
        inside_near = [c for c in world.cars if c.id in explicit and (c.type, c.color) in near
                       and c.footprint().intersects(union)]
        eoi_combos = set()
        for other in scenario.mission.eois:
            a = named_attributes(other.description)
            eoi_combos |= {(t, c) for t in a.types for c in a.colors}
        if near - eoi_combos:
            assert inside_near, f"no near miss for {e.description}"


def test_kozs_stay_clear_of_aois_and_start(generated):
    scenario, _ = generated
    start = Point(scenario.mission.start.x, scenario.mission.start.y)
    for k in scenario.mission.kozs:
        poly = Polygon(k.polygon)
        assert not any(poly.intersects(a) for a in _aois(scenario))
        assert not poly.contains(start)


def test_some_koz_blocks_a_straight_flight_between_aois():
    crossing = 0
    for seed in range(50000, 50020):
        s = generate_scenario(GeneratorRequest(seed=seed, n_aois=3, n_kozs=3))
        centres = [Polygon(a.polygon).centroid for a in s.mission.aois]
        lines = [LineString([a, b]) for i, a in enumerate(centres) for b in centres[i + 1:]]
        crossing += any(Polygon(k.polygon).intersects(line) for k in s.mission.kozs for line in lines)
    assert crossing >= 10


@pytest.mark.parametrize("eois,aois,kozs", [(1, 2, 0), (4, 6, 4), (2, 3, 1)])
def test_requested_counts_are_honoured(eois, aois, kozs):
    s = generate_scenario(GeneratorRequest(seed=50010, n_eois=eois, n_aois=aois, n_kozs=kozs,
                                           weather="snow", time_of_day="night"))
    assert (len(s.mission.eois), len(s.mission.aois), len(s.mission.kozs)) == (eois, aois, kozs)
    assert (s.world.weather, s.world.time_of_day) == ("snow", "night")


@pytest.mark.parametrize("field,value", [("n_eois", 0), ("n_eois", 5), ("n_aois", 1), ("n_aois", 7),
                                         ("n_kozs", -1), ("n_kozs", 5), ("seed", -1)])
def test_out_of_range_requests_are_rejected(field, value):
    with pytest.raises(ValueError):
        GeneratorRequest(**{"seed": 1, field: value})


def test_same_arguments_same_bytes_across_processes(tmp_path):
    outs = []
    for i in range(2):
        out = tmp_path / f"s{i}.json"
        subprocess.run([sys.executable, "-m", "neusis", "scenario", "generate", "--seed", "50042",
                        "--weather", "fog", "-o", str(out)], check=True, capture_output=True)
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    assert outs[0].decode() == scenario_json(generate_scenario(GeneratorRequest(seed=50042, weather="fog")))


def test_different_seeds_different_worlds():
    a = generate_scenario(GeneratorRequest(seed=50000))
    b = generate_scenario(GeneratorRequest(seed=50001))
    assert scenario_json(a) != scenario_json(b)
    assert resolve_world(a).layout.houses != resolve_world(b).layout.houses


@pytest.fixture(scope="module", params=[50000, 50001, 50007])
def compound(request):
    scenario = generate_scenario(GeneratorRequest(seed=request.param, compound=True))
    return scenario, resolve_world(scenario)


def test_compound_descriptions_match_the_truth_alone_and_a_wrong_reading_has_its_trap(compound):
    scenario, world = compound
    union = shapely.union_all(_aois(scenario))
    explicit = {c.id for c in scenario.world.cars}
    inside = [c for c in world.cars if c.footprint().intersects(union)]
    formulas = [parse_description(e.description) for e in scenario.mission.eois]
    for e, d in zip(scenario.mission.eois, formulas):
        assert [c.id for c in inside if d.holds(c.color, c.type)] == [scenario.truth[e.id]], e.description
        truth = world.car(scenario.truth[e.id])
        forms = [f for f in compound_forms(truth.type, truth.color) if f[1] == e.description]
        assert forms, f"{e.description!r} is not a compound form of a {truth.color} {truth.type}"
        _, _, misread = forms[0]
        traps = [m for m in misread if not any(f.holds(m[1], m[0]) for f in formulas)]
        if traps:  # a car the wrong reading would pick is parked in the AOIs
            assert any((c.type, c.color) in traps for c in inside if c.id in explicit), e.description
    assert scenario_problems(scenario) == []


def test_compound_scenarios_use_every_kind_of_description():
    texts = [e.description for seed in range(50000, 50012)
             for e in generate_scenario(GeneratorRequest(seed=seed, compound=True)).mission.eois]
    assert any(" or " in t for t in texts), "disjunction"
    assert any("that is not" in t for t in texts), "negation"
    assert any(w in t.split() for t in texts for w in ("saloon", "crimson", "scarlet", "navy", "grey", "gray",
                                                       "crossover", "4x4")), "synonyms"
    assert all(parse_description(t).formula_text for t in texts)


def test_compound_is_off_by_default_and_changes_only_the_descriptions_path():
    plain = generate_scenario(GeneratorRequest(seed=50003))
    assert all(named_attributes(e.description).colors and " or " not in e.description
               and "not" not in e.description for e in plain.mission.eois)
