"""Scoring EOI reports (mission.score_reports): exact hand-computed cases and metric properties."""

from __future__ import annotations

import copy
import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mission
from mission import EOIReport, ScenarioError, score_reports

SUV_Z = mission.CAR_DIMENSIONS["suv"][2] / 2      # 0.925: reports are scored against the box centre
SEDAN_Z = mission.CAR_DIMENSIONS["sedan"][2] / 2  # 0.725
CAR1 = (-50.0, -50.0, SUV_Z)     # red SUV, truth of eoi1
CAR2 = (100.0, 100.0, SEDAN_Z)   # white sedan, truth of eoi2
CAR3 = (-50.0, 60.0, SEDAN_Z)    # a decoy


def scenario_data() -> dict[str, Any]:
    return {
        "format": "neusis-scenario/1",
        "mission": {
            "start": {"x": 0.0, "y": 0.0},
            "eois": [{"id": "eoi1", "description": "a red SUV"}, {"id": "eoi2", "description": "a white sedan"}],
            "aois": [{"id": "aoi1", "polygon": [[-100.0, -100.0], [150.0, -100.0], [150.0, 150.0], [-100.0, 150.0]],
                      "priors": {"eoi1": 0.5, "eoi2": 0.5}}],
        },
        "world": {
            "seed": 3, "size_m": 400.0, "generate": False,
            "cars": [
                {"id": "car1", "type": "suv", "color": "red", "x": -50.0, "y": -50.0, "yaw": 0.3},
                {"id": "car2", "type": "sedan", "color": "white", "x": 100.0, "y": 100.0, "yaw": 1.0},
                {"id": "car3", "type": "sedan", "color": "red", "x": -50.0, "y": 60.0, "yaw": 0.0},
            ],
        },
        "truth": {"eoi1": "car1", "eoi2": "car2"},
    }


SCENARIO = mission.parse_scenario(scenario_data())
WORLD = mission.resolve_world(SCENARIO)


def at(eoi: str, p: tuple[float, float, float], t: float, dx: float = 0.0, dy: float = 0.0,
       dz: float = 0.0) -> EOIReport:
    return EOIReport(eoi, p[0] + dx, p[1] + dy, p[2] + dz, t)


# ------------------------------------------------------------------------------------------------ exact cases

def test_report_at_the_car_centre_is_correct() -> None:
    s = score_reports(SCENARIO, [at("eoi1", CAR1, 12.0)])
    assert (s.n_eois, s.n_reports, s.n_correct_reports) == (2, 1, 1)
    assert s.found == {"eoi1": True, "eoi2": False}
    assert s.first_correct_t == {"eoi1": 12.0, "eoi2": None}


@pytest.mark.parametrize("offset, correct", [
    ((3.0, 4.0, 0.0), True),    # exactly 5 m (3-4-5): inside, the rule is <= 5 m
    ((0.0, 0.0, 5.0), True),    # 5 m straight up: the distance is 3D
    ((4.99, 0.0, 0.0), True),
    ((5.01, 0.0, 0.0), False),
    ((0.0, -5.01, 0.0), False),
    ((3.0, 3.0, 3.0), False),   # 5.196 m in 3D although 4.24 m in the plane
    ((0.0, 0.0, -SUV_Z), True),  # on the ground under the centre
])
def test_match_radius_is_5m_in_3d(offset: tuple[float, float, float], correct: bool) -> None:
    s = score_reports(SCENARIO, [at("eoi1", CAR1, 1.0, *offset)])
    assert s.n_correct_reports == int(correct)
    assert s.found["eoi1"] is correct


def test_report_for_the_wrong_eoi_near_another_eois_car_is_wrong() -> None:
    s = score_reports(SCENARIO, [at("eoi1", CAR2, 5.0), at("eoi2", CAR1, 6.0), at("eoi1", CAR3, 7.0)])
    assert s.n_reports == 3 and s.n_correct_reports == 0
    assert s.found == {"eoi1": False, "eoi2": False}
    assert (s.precision, s.recall, s.f1, s.success_rate) == (0.0, 0.0, 0.0, 0.0)


def test_report_for_an_unknown_eoi_counts_as_a_wrong_report() -> None:
    s = score_reports(SCENARIO, [at("eoi9", CAR1, 1.0), at("eoi1", CAR1, 2.0)])
    assert (s.n_reports, s.n_correct_reports) == (2, 1)
    assert "eoi9" not in s.found
    assert s.precision == 0.5


def test_metrics_of_a_mixed_set_of_reports() -> None:
    reports = [
        at("eoi1", CAR1, 30.0, dx=1.0),       # correct
        at("eoi1", CAR1, 40.0, dy=-2.0),      # correct again (duplicates count as correct reports)
        at("eoi1", CAR3, 10.0),               # wrong: the decoy
        at("eoi2", CAR1, 20.0),               # wrong: another EOI's car
        at("eoi2", CAR2, 50.0, dx=6.0),       # wrong: 6 m off
    ]
    s = score_reports(SCENARIO, reports)
    assert (s.n_reports, s.n_correct_reports) == (5, 2)
    assert s.precision == pytest.approx(2 / 5)
    assert s.recall == pytest.approx(1 / 2) and s.success_rate == pytest.approx(1 / 2)
    assert s.f1 == pytest.approx(2 * 0.4 * 0.5 / 0.9)  # 4/9
    assert s.first_correct_t == {"eoi1": 30.0, "eoi2": None}
    assert s.search_times() == [30.0]


def test_all_found() -> None:
    s = score_reports(SCENARIO, [at("eoi2", CAR2, 80.0), at("eoi1", CAR1, 95.5)])
    assert (s.precision, s.recall, s.f1, s.success_rate) == (1.0, 1.0, 1.0, 1.0)


def test_first_correct_time_is_the_earliest_correct_report_whatever_the_list_order() -> None:
    reports = [
        at("eoi2", CAR2, 90.0),
        at("eoi1", CAR1, 70.0),
        at("eoi2", CAR2, 15.0, dz=2.0),
        at("eoi1", CAR1, 5.0, dx=9.0),    # earliest for eoi1, but wrong
        at("eoi1", CAR1, 45.0, dy=0.5),
    ]
    s = score_reports(SCENARIO, reports)
    assert s.first_correct_t == {"eoi1": 45.0, "eoi2": 15.0}
    assert s.search_times() == [15.0, 45.0]  # sorted: the 1st EOI found, then the 2nd
    assert score_reports(SCENARIO, list(reversed(reports))) == s


def test_no_reports_scores_zero() -> None:
    s = score_reports(SCENARIO, [])
    assert (s.n_eois, s.n_reports, s.n_correct_reports) == (2, 0, 0)
    assert (s.precision, s.recall, s.f1, s.success_rate) == (0.0, 0.0, 0.0, 0.0)
    assert s.found == {"eoi1": False, "eoi2": False}
    assert s.first_correct_t == {"eoi1": None, "eoi2": None}
    assert s.search_times() == []


def test_custom_radius_and_explicit_world() -> None:
    reports = [at("eoi1", CAR1, 1.0, dx=7.0)]
    assert score_reports(SCENARIO, reports).n_correct_reports == 0
    assert score_reports(SCENARIO, reports, world=WORLD, radius_m=7.5).n_correct_reports == 1
    assert score_reports(SCENARIO, reports, radius_m=6.99).n_correct_reports == 0


def test_truth_can_be_a_generated_car() -> None:
    data = scenario_data()
    data["world"].update({"generate": True, "seed": 11, "size_m": 300.0, "cars": []})
    layout = mission.layout_for(mission.parse_scenario({**data, "truth": {}}))
    target = layout.cars[0]
    data["truth"] = {"eoi1": target.id, "eoi2": layout.cars[1].id}
    scen = mission.parse_scenario(data)
    s = score_reports(scen, [EOIReport("eoi1", target.x + 1.0, target.y, 0.0, 3.0)])
    assert s.found["eoi1"] and s.n_correct_reports == 1


def test_missing_truth_raises_scenario_error_naming_the_eoi() -> None:
    data = scenario_data()
    data["truth"] = {"eoi1": "car1"}
    scen = mission.parse_scenario(data)  # a scenario may lack truth; scoring it cannot
    with pytest.raises(ScenarioError) as info:
        score_reports(scen, [at("eoi1", CAR1, 1.0)])
    assert info.value.field == "truth.eoi2"
    assert "truth.eoi2" in str(info.value)
    data["truth"] = {}
    with pytest.raises(ScenarioError) as info:
        score_reports(mission.parse_scenario(data), [])
    assert info.value.field == "truth.eoi1"


# ------------------------------------------------------------------------------------------------ properties

CARS = {"eoi1": CAR1, "eoi2": CAR2}

report_st = st.builds(
    lambda eoi, base, dx, dy, dz, t: EOIReport(eoi, base[0] + dx, base[1] + dy, base[2] + dz, t),
    eoi=st.sampled_from(["eoi1", "eoi2", "eoi3"]),
    base=st.sampled_from([CAR1, CAR2, CAR3]),
    dx=st.floats(-8.0, 8.0), dy=st.floats(-8.0, 8.0), dz=st.floats(-3.0, 3.0),
    t=st.floats(0.0, 300.0),
)


def _is_correct(r: EOIReport) -> bool:
    return r.eoi_id in CARS and math.dist((r.x, r.y, r.z), CARS[r.eoi_id]) <= mission.MATCH_RADIUS_M


@settings(max_examples=200, deadline=None)
@given(reports=st.lists(report_st, max_size=12))
def test_metric_invariants(reports: list[EOIReport]) -> None:
    s = score_reports(SCENARIO, reports, world=WORLD)
    assert 0.0 <= s.f1 <= 1.0
    assert 0.0 <= s.precision <= 1.0 and 0.0 <= s.recall <= 1.0
    assert s.success_rate == s.recall
    if s.precision > 0 and s.recall > 0:
        assert min(s.precision, s.recall) - 1e-12 <= s.f1 <= max(s.precision, s.recall) + 1e-12
    # an independent oracle
    assert s.n_reports == len(reports)
    assert s.n_correct_reports == sum(map(_is_correct, reports))
    for eoi in CARS:
        times = [r.t for r in reports if r.eoi_id == eoi and _is_correct(r)]
        assert s.found[eoi] == bool(times)
        assert s.first_correct_t[eoi] == (min(times) if times else None)
    assert s.search_times() == sorted(t for t in s.first_correct_t.values() if t is not None)


@settings(max_examples=200, deadline=None)
@given(reports=st.lists(report_st, max_size=10), eoi=st.sampled_from(["eoi1", "eoi2"]),
       dx=st.floats(-3.0, 3.0), dy=st.floats(-3.0, 3.0), t=st.floats(0.0, 300.0))
def test_adding_a_correct_report_never_lowers_recall(reports, eoi, dx, dy, t) -> None:
    before = score_reports(SCENARIO, reports, world=WORLD)
    extra = at(eoi, CARS[eoi], t, dx=dx, dy=dy)
    after = score_reports(SCENARIO, [*copy.copy(reports), extra], world=WORLD)
    assert after.recall >= before.recall
    assert after.found[eoi]
    assert after.n_correct_reports == before.n_correct_reports + 1
    assert after.precision >= before.precision - 1e-12  # a correct report never lowers precision either
    ft = after.first_correct_t[eoi]
    assert ft == (t if before.first_correct_t[eoi] is None else min(t, before.first_correct_t[eoi]))
