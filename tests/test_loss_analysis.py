"""Loss analysis: the stage that lost an EOI, from its trace; eois.json of real runs; `neusis explain --eoi`."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest

from mission.descriptions import parse_description
from neusis.cli import main
from neusis.loss_analysis import STAGES, EOITrace, loss_stage, loss_table, stage_counts
from neusis.run_config import PRESETS
from neusis.runner import MissionRunner
from reasoner import SandboxConfig
from sim import NavigationErrorConfig, NavigationTrack
from tests.scenes import bare_scenario

GOOD = EOITrace("e", "a red SUV", "c1", "red", "suv", frames_in_view=9, first_in_view_t=1.0, frames_detected=6,
                first_detected_t=1.5, colours={"red": 6}, types={"suv": 6}, position_errors_m=[0.4, 0.6],
                object_id=3, object_distance_m=0.5, object_observations=6, object_colour="red", object_type="suv",
                object_p_match=0.93, object_peak_p_match=0.95)


def _with(**changes) -> EOITrace:
    return dataclasses.replace(GOOD, **changes)


@pytest.mark.parametrize("trace,name,detail", [
    (_with(found=True, found_t=40.0, report_object_id=3, report_distance_m=0.5, report_t=300.0), "found", "at 40.0 s"),
    (_with(frames_in_view=0, first_in_view_t=None, frames_detected=0), "never in view", ""),
    (_with(frames_detected=0, colours={}, types={}), "not detected", "in view in 9 frames"),
    (_with(object_colour="orange"), "misclassified", "colour orange, is red"),
    (_with(object_colour=None, object_type=None, colours={"red": 1, "orange": 4}, types={"sedan": 5}),
     "misclassified", "colour orange, is red; type sedan, is suv"),
    (_with(object_id=None, position_errors_m=[7.0, 8.0, 9.5]), "mislocalised", "8.0 m from the car"),
    # no world objects (a row without a world model): looks on the car are judged by their own P(match)
    (_with(object_id=None, position_errors_m=[7.0, 8.0, 9.5], looks_peak_p_match=0.9), "mislocalised", "8.0 m"),
    (_with(object_id=None, looks_peak_p_match=0.5), "below threshold", "at most 0.50 < 0.7"),
    (_with(object_id=None, looks_peak_p_match=0.9, report_object_id=8, report_distance_m=41.0), "reported wrongly",
     "a look on the car reached P(match) 0.90; the report lies 41 m away"),
    (_with(object_id=None, looks_peak_p_match=0.9), "reported too late", "P(match) 0.90 reached"),
    (_with(object_p_match=0.4, object_peak_p_match=0.55), "below threshold", "P(match) 0.40, at most 0.55 < 0.7"),
    (_with(), "reported too late", "P(match) 0.95 reached"),
    (_with(report_object_id=8, report_distance_m=41.0), "reported wrongly", "object 8 41 m away"),
])
def test_the_first_stage_that_failed_is_named(trace: EOITrace, name: str, detail: str) -> None:
    stage = loss_stage(trace, 0.7)
    assert stage.name == name and detail in stage.detail, str(stage)


def test_an_earlier_stage_names_a_report_on_another_car_and_compound_descriptions_hold() -> None:
    lost = _with(frames_detected=0, report_object_id=8, report_distance_m=120.0)
    assert str(loss_stage(lost, 0.7)) == "not detected (in view in 9 frames; reported on another object 120 m away)"
    either = _with(description="a red or orange SUV", object_colour="orange")  # orange satisfies the description
    holds = parse_description(either.description).holds
    assert loss_stage(either, 0.7, holds).name == "reported too late"
    assert loss_stage(either, 0.7).name == "misclassified"


def test_stage_counts_and_the_loss_table() -> None:
    runs = [{"config_name": "a", "stages": {"e1": "found (at 3 s)", "e2": "never in view"}},
            {"config_name": "a", "stages": {"e1": "misclassified (colour orange, is red)"}},
            {"config_name": "b"}]
    assert stage_counts(["found", "never in view", "found (at 2 s)"]) == {"found": 2, "never in view": 1}
    lines = loss_table(runs, ["a", "b"])
    assert lines[2].startswith("| config | EOIs | found | never in view | not detected | misclassified |")
    assert "| a | 3 | 1 | 1 | 0 | 1 | 0 | 0 | 0 | 0 |" in lines and len(lines) == 5
    assert STAGES[0] == "found"


def _fly(tmp_path: Path, car: dict, limit_s: float, **environment: object) -> tuple[Path, dict]:
    s = bare_scenario([car])
    s = s.model_copy(update={"mission": s.mission.model_copy(update={"time_limit_s": limit_s})})
    config = PRESETS["oracle"].model_copy(update={"sandbox": SandboxConfig(isolation="none"),
                                                   "environment_options": environment})
    metrics = MissionRunner(s, config, tmp_path, cache_dir=str(tmp_path / "cache")).run()
    return tmp_path, metrics


def test_a_car_on_the_first_leg_is_in_view_detected_and_found(tmp_path: Path, capsys) -> None:
    out, metrics = _fly(tmp_path, {"id": "red1", "type": "suv", "color": "red", "x": 0.0, "y": -35.0, "yaw": 0.3}, 10.0)
    doc = json.loads((out / "eois.json").read_text())
    (e,) = doc["eois"]
    assert doc["format"] == "neusis-eois/1" and e["car"] == "red1" and e["frames_in_view"] > 0
    assert e["frames_detected"] > 0 and e["colours"].get("red", 0) > 0 and min(e["position_errors_m"]) < 2.0
    assert metrics["found"]["e"] and e["stage"] == "found"
    assert e["looks_peak_p_match"] is not None and e["looks_peak_p_match"] >= 0.7  # the look that was reported
    assert any(hit and p >= 0.7 for p, hit in doc["calibration"]), "the found car's object is a true, confident pair"
    assert main(["explain", str(out), "--eoi", "e"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("== where each EOI stands (loss analysis)\ne ('a red SUV', car red1, a red suv): found")
    assert main(["explain", str(out), "--eoi", "nope"]) == 2
    assert "no EOI 'nope'" in capsys.readouterr().err


def test_with_a_navigation_error_the_car_is_followed_from_the_true_pose(tmp_path: Path) -> None:
    """The frames' cameras are the UAV's estimate, tens of metres off here; the trace still finds the car in view
    and detected where it truly was (seen from the steps' true poses)."""
    error = {"position_sd_m": 30.0, "heading_sd_deg": 0.0, "correlation_s": 600.0}
    car = {"id": "red1", "type": "suv", "color": "red", "x": 0.0, "y": -35.0, "yaw": 0.3}
    s = bare_scenario([car])
    dx, dy, _ = NavigationTrack(NavigationErrorConfig(**error), s.world.seed, 10.0).at(0.0)
    assert math.hypot(dx, dy) > 15.0  # the estimate is far off: its camera would not see the car where it is
    out, _ = _fly(tmp_path, car, 10.0, navigation_error=error)
    (e,) = json.loads((out / "eois.json").read_text())["eois"]
    assert e["frames_in_view"] > 0 and e["frames_detected"] > 0


def test_a_car_the_camera_never_reaches_is_never_in_view(tmp_path: Path) -> None:
    out, metrics = _fly(tmp_path, {"id": "far", "type": "suv", "color": "red", "x": -45.0, "y": -45.0, "yaw": 0.0},
                        1.0)
    (e,) = json.loads((out / "eois.json").read_text())["eois"]
    assert not metrics["found"]["e"] and e["frames_in_view"] == 0 and e["stage"] == "never in view"


def test_an_offline_report_on_the_car_without_an_online_one_is_said_so() -> None:
    lucky = _with(object_colour="white", colour="silver", report_object_id=3, report_distance_m=0.4)
    assert str(loss_stage(lucky, 0.7)) == "misclassified (colour white, is silver; only the offline report lies on the car)"
