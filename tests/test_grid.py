"""GRiD: programs per EOI on frames, tool results shared, fallback on failure, typed observations."""

from __future__ import annotations

import math

import pytest


from grid import EOIProgram, FrameObservations, Grid
from mission.descriptions import parse_description
from mission.frame import CameraPose
from neusis.agent import truth_resources
from reasoner import Program, Reasoner, Sandbox, SandboxConfig, synthesize
from sim import BuiltinSimulator, SimConfig
from tools import Registry, ToolConfig

from tests.scenes import bare_scenario

ORACLE = {t: "oracle" for t in ("segment", "classify_object_attributes", "classify_object_types")}
TOOLS = sorted(Registry.discover().tools)


@pytest.fixture(scope="module")
def scene():
    cars = [{"id": "red1", "type": "suv", "color": "red", "x": 10.0, "y": 0.0, "yaw": 0.3},
            {"id": "blue1", "type": "sedan", "color": "blue", "x": 14.0, "y": 6.0, "yaw": 1.2}]
    scenario = bare_scenario(cars)
    sim = BuiltinSimulator(SimConfig(segmentation=True))
    sim.reset(scenario)
    frames = [sim.render(CameraPose.from_angles(-2.0 + 0.3 * k, 0.0, 16.0, 0.2, -math.atan2(16.0, 12.0)),
                         t=0.5 * k, index=k) for k in range(3)]
    resources = truth_resources(sim)
    sim.close()
    return frames, resources


def oracle_sandbox(resources) -> Sandbox:
    cfg = ToolConfig(backends={"find": "counting", **ORACLE}, modules=["tests.grid_plugin_tools"])
    return Sandbox(cfg, resources, SandboxConfig(isolation="none"))


def eoi(eoi_id: str, text: str, code: str | None = None) -> EOIProgram:
    d = parse_description(text)
    fallback = synthesize(d, TOOLS)
    return EOIProgram(eoi_id, d, Program(code) if code else fallback, fallback)


def test_observations_match_the_right_eoi_and_find_runs_once_per_frame(scene) -> None:
    frames, resources = scene
    sb = oracle_sandbox(resources)
    grid = Grid(sb, [eoi("red_suv", "a red SUV"), eoi("blue_sedan", "a blue sedan"), eoi("not_white", "not white")])
    out = [grid.process(f) for f in frames]
    assert sb.resources.shared["find_calls"] == len(frames)  # three programs, one find per frame
    last = out[-1]
    assert isinstance(last, FrameObservations) and not last.errors and last.t == frames[-1].t
    by_colour = {o.colors.best()[0]: o for o in last.observations}
    assert set(by_colour) == {"red", "blue"}
    red, blue = by_colour["red"], by_colour["blue"]
    assert red.matches["red_suv"] > 0.95 and red.matches["blue_sedan"] < 0.05 and red.matches["not_white"] > 0.95
    assert blue.matches["blue_sedan"] > 0.95 and blue.matches["red_suv"] < 0.05
    assert math.dist(red.point.xyz[:2], (10.0, 0.0)) < 1.5 and red.frame_index == 2
    assert red.camera is frames[-1].camera and red.pose == frames[-1].pose


def test_each_tools_time_is_counted_once_per_frame_whichever_program_asked_first(scene) -> None:
    """`tool_seconds` holds the seconds in each tool over the frame's programs: the shared `find` once, not
    once per program, and within the programs' own time."""
    frames, resources = scene
    sb = oracle_sandbox(resources)
    sb.resources.shared["find_sleep_s"] = 0.05
    grid = Grid(sb, [eoi("red_suv", "a red SUV"), eoi("blue_sedan", "a blue sedan"), eoi("not_white", "not white")])
    out = grid.process(frames[0])
    assert 0.05 <= out.tool_seconds["find"] < 0.09  # three programs, one call
    assert {"find", "segment", "project_to_3d", "classify_object_attributes"} <= set(out.tool_seconds)
    assert sum(out.tool_seconds.values()) <= sum(out.program_seconds.values())


def test_a_failing_program_is_replaced_by_the_fallback_on_the_same_frame(scene) -> None:
    frames, resources = scene
    sb = oracle_sandbox(resources)
    broken = "def find_eoi(frame, query):\n    cars = find(frame, query.object_name)\n    return cars[99]\n"
    grid = Grid(sb, [eoi("red_suv", "a red SUV", broken), eoi("blue_sedan", "a blue sedan")])
    first = grid.process(frames[0])
    assert first.errors["red_suv"].kind == "runtime" and first.errors["red_suv"].type == "IndexError"
    assert first.errors["red_suv"].line == 3 and first.fallbacks == ("red_suv",)
    assert any("red_suv" in o.matches for o in first.observations)  # the fallback ran on this frame
    assert sb.resources.shared["find_calls"] == 1  # ... reusing the frame's tool results
    second = grid.process(frames[1])
    assert not second.errors and not second.fallbacks and grid.active("red_suv") is grid.eois["red_suv"].fallback


def test_a_program_that_does_not_validate_starts_on_the_fallback(scene) -> None:
    frames, resources = scene
    grid = Grid(oracle_sandbox(resources), [eoi("e", "a red SUV", "import os\n")])
    assert grid.eois["e"].failed.kind == "validation"
    out = grid.process(frames[0])
    assert not out.errors and out.observations


def test_grid_from_the_reasoner_in_the_process_sandbox(scene) -> None:
    frames, resources = scene
    cfg = ToolConfig(backends={"find": "oracle", **ORACLE})
    with Sandbox(cfg, resources, SandboxConfig()) as sb:
        reasoner = Reasoner(Registry.discover(), checker=lambda p, q: sb.trial(p, q).error)
        grid = Grid.for_descriptions([("e1", "a red SUV"), ("e2", "a blue or green sedan")], reasoner, sb)
        assert {e.record.source for e in grid.eois.values()} == {"synthesizer"}
        out = [grid.process(f) for f in frames]
        assert all(not o.errors for o in out)
        tracked = [o.track_id for o in out[-1].observations]
        assert all(t is not None for t in tracked) and len(set(tracked)) == 2
        assert sb.worker_pid is not None
