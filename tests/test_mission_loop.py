"""The mission loop's extension slots, proved from outside the package: an environment that reaches the built-in
simulator only through the `Environment` protocol, a planner and an observer registered in this file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mission import GeneratorRequest, generate_scenario
from mission.frame import Frame, Pose
from mission.maps import PriorMaps
from mission.schema import Scenario
from neusis.cli import main
from neusis.loop import LoopObserver, RunStart, Tick
from neusis.observers.metrics import MACHINE_KEYS
from neusis.observers import ObserverContext, observer
from neusis.run_config import PRESETS, ConfigError, RunConfig, load_config
from neusis.runner import MissionRunner
from sim import (BuiltinSimulator, CameraSpec, CameraViews, Command, Environment, EnvironmentSettings, FlyPath,
                 GroundTruth, Rewindable, SimConfig, StepResult, environment)
from snac import (BELIEF_CHANGED, EOI_REPORTED, PLAN_DONE, START, AOIVisit, BoustrophedonCoverage, PlannerContext, PlanningState,
                  ReplanTriggers, StagedPlanner, planner, truncate)
from worldmodel import AOIBeliefs

HERE = __name__  # this module, as a plugin module name


class ProtocolOnly:
    """The built-in simulator behind exactly the `Environment` protocol: no ground truth, no free camera."""

    def __init__(self, settings: EnvironmentSettings) -> None:
        self._sim = BuiltinSimulator(SimConfig(width=settings.width, height=settings.height))

    @property
    def camera(self) -> CameraSpec:
        return self._sim.camera

    def reset(self, scenario: Scenario) -> Frame:
        return self._sim.reset(scenario)

    def command(self, command: Command) -> None:
        self._sim.command(command)

    def step(self, dt: float) -> StepResult:
        return self._sim.step(dt)

    def frame(self) -> Frame:
        return self._sim.frame()

    @property
    def time_s(self) -> float:
        return self._sim.time_s

    def pose(self) -> Pose:
        return self._sim.pose()

    def prior_maps(self) -> PriorMaps:
        return self._sim.prior_maps()

    def close(self) -> None:
        self._sim.close()


class CountingRewinds(BuiltinSimulator):
    """The built-in simulator, counting the loop's checkpoints and rewinds in `LOG` (tests)."""

    LOG: list[str] = []

    def checkpoint(self) -> object:
        self.LOG.append("checkpoint")
        return super().checkpoint()

    def restore(self, checkpoint: object) -> None:
        self.LOG.append("restore")
        super().restore(checkpoint)


@environment("test-counting-rewinds")
def counting_rewinds(settings: EnvironmentSettings) -> CountingRewinds:
    """The built-in simulator, counting checkpoints and rewinds (tests)."""
    return CountingRewinds(SimConfig(width=settings.width, height=settings.height, segmentation=settings.ground_truth))


@environment("test-protocol-only")
def protocol_only(settings: EnvironmentSettings) -> ProtocolOnly:
    """The built-in simulator seen through the Environment protocol alone (tests)."""
    return ProtocolOnly(settings)


class MostLikelyFirst:
    """Selection: the AOIs not yet swept, most expected EOIs first (from the typed belief map)."""

    def select(self, state: PlanningState) -> list[AOIVisit]:
        ids = [a.id for a in state.mission.aois]
        return [AOIVisit(a) for a in sorted(ids, key=lambda a: (-state.beliefs.mass(a), a))]


@planner("test-most-likely-first")
def most_likely_first(context: PlannerContext) -> StagedPlanner:
    """AOIs by belief mass, boustrophedon sweeps, replanning after every report (tests)."""
    return StagedPlanner(MostLikelyFirst(), BoustrophedonCoverage(context.mission, context.navigator, context.swath_m),
                         context.navigator, ReplanTriggers(plan_done=True, eoi_reported=True))


@planner("test-belief-driven")
def belief_driven(context: PlannerContext) -> StagedPlanner:
    """AOIs by belief mass, a new plan only when a belief moved by more than 0.05 (tests)."""
    return StagedPlanner(MostLikelyFirst(), BoustrophedonCoverage(context.mission, context.navigator, context.swath_m),
                         context.navigator, ReplanTriggers(plan_done=False, belief_change=0.05))


class TickCounter(LoopObserver):
    """Counts ticks and writes the count and the first plan's AOIs at the end."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.ticks = 0
        self.first: list[str] = []

    def on_start(self, start: RunStart) -> None:
        self.first = start.plan.aois()

    def on_tick(self, tick: Tick) -> None:
        self.ticks += 1

    def on_end(self, end) -> None:
        (self.out / "ticks.json").write_text(json.dumps({"ticks": self.ticks, "first": self.first}))


@observer("test-tick-counter")
def tick_counter(context: ObserverContext) -> TickCounter:
    """Writes ticks.json (tests)."""
    return TickCounter(context.out)


def _scenario(limit_s: float = 20.0) -> Scenario:
    s = generate_scenario(GeneratorRequest(seed=50001))
    return s.model_copy(update={"mission": s.mission.model_copy(update={"time_limit_s": limit_s})})


def _events(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


WALL = MACHINE_KEYS


def test_the_protocol_only_environment_is_not_a_simulator() -> None:
    env = ProtocolOnly(EnvironmentSettings())
    assert isinstance(env, Environment)
    assert not isinstance(env, GroundTruth) and not isinstance(env, CameraViews) and not isinstance(env, Rewindable)
    sim = BuiltinSimulator()
    assert isinstance(sim, GroundTruth) and isinstance(sim, CameraViews) and isinstance(sim, Rewindable)


def test_a_restored_checkpoint_flies_and_renders_the_same() -> None:
    """Step, render, rewind, step again: the same time, pose, KOZ events and pixels (the noise of the frame counter)."""
    sim = BuiltinSimulator(SimConfig(width=96, height=72))
    scenario = _scenario()
    sim.reset(scenario)
    s = scenario.mission.start
    sim.command(FlyPath(((s.x + 40, s.y, s.z), (s.x + 40, s.y + 40, s.z)), 10.0))
    sim.step(1.0)
    saved = sim.checkpoint()
    first = [(sim.step(0.5), sim.frame()) for _ in range(3)]
    sim.restore(saved)
    again = [(sim.step(0.5), sim.frame()) for _ in range(3)]
    for (a, fa), (b, fb) in zip(first, again):
        assert a == b and fa.index == fb.index and fa.t == fb.t
        assert np.array_equal(fa.rgb, fb.rgb) and np.array_equal(fa.depth, fb.depth)
    sim.restore(saved)  # a checkpoint restores more than once
    assert sim.time_s == pytest.approx(1.0)
    sim.reset(scenario)
    with pytest.raises(ValueError, match="since its last reset"):
        sim.restore(saved)
    with pytest.raises(ValueError, match="not a checkpoint"):
        sim.restore(object())


def test_stepping_ahead_changes_nothing_but_the_wall_time(tmp_path: Path) -> None:
    """The loop renders the next frame while the agent works and rewinds when a new plan changes that step:
    with and without it, the same events (every frame, plan and report), metrics and report."""
    config = RunConfig(perception="oracle", planner="test-most-likely-first", environment="test-counting-rewinds",
                       plugins=[HERE], stop_when_all_reported=False)
    scenario = _scenario(40.0)
    CountingRewinds.LOG.clear()
    a = MissionRunner(scenario, config, tmp_path / "ahead", cache_dir=str(tmp_path / "c")).run()
    log = list(CountingRewinds.LOG)
    off = config.model_copy(update={"step_ahead": False})
    CountingRewinds.LOG.clear()
    b = MissionRunner(scenario, off, tmp_path / "in-turn", cache_dir=str(tmp_path / "c")).run()
    assert CountingRewinds.LOG == []
    plans = [e for e in _events(tmp_path / "ahead") if e["event"] == "plan"]
    assert a["status"] == b["status"] == "time_limit" and a["frames"] == 80
    assert log.count("checkpoint") == a["frames"] - 1  # every tick but the last made the next one ahead
    assert log.count("restore") == len(plans) - 1  # each new plan after the first rewound one step
    # GRiD ran every frame made ahead, and each rewind undid its run too
    assert a["frames_ahead"] == {"run": a["frames"] - 1, "undone": len(plans) - 1, "prefetched": 0}  # oracles
    assert b["frames_ahead"] == {"run": 0, "undone": 0, "prefetched": 0}
    assert len(plans) >= 3

    def timeless(events: list[dict]) -> list[dict]:
        return [{k: v for k, v in e.items() if k not in ("grid_ms", "config", "source", "attempts")}  # the cache
                for e in events]
    assert timeless(_events(tmp_path / "ahead")) == timeless(_events(tmp_path / "in-turn"))
    assert {k: v for k, v in a.items() if k not in WALL} == {k: v for k, v in b.items() if k not in WALL}
    assert (tmp_path / "ahead" / "report.json").read_text() == (tmp_path / "in-turn" / "report.json").read_text()


def test_prefetching_the_next_frame_changes_nothing_but_the_wall_time(tmp_path: Path) -> None:
    """With the default perception the sandbox worker gets each next frame while it still runs this frame's
    programs, and CarNet starts on it (`Grid.prefetch`): with and without that, the same events, metrics and
    report."""
    scenario = _scenario(15.0)
    on = PRESETS["neusis"].model_copy(update={"stop_when_all_reported": False})
    off = on.model_copy(update={"sandbox": on.sandbox.model_copy(update={"prefetch": False})})
    a = MissionRunner(scenario, on, tmp_path / "on", cache_dir=str(tmp_path / "c")).run()
    b = MissionRunner(scenario, off, tmp_path / "off", cache_dir=str(tmp_path / "c")).run()
    assert a["status"] == b["status"] == "time_limit" and a["frames"] == b["frames"] == 30
    # frames run from a prefetch: most of them (not the first, nor one re-made after a new plan's rewind)
    assert a["frames"] // 2 < a["frames_ahead"]["prefetched"] < a["frames"]
    assert b["frames_ahead"]["prefetched"] == 0

    def timeless(events: list[dict]) -> list[dict]:
        return [{k: v for k, v in e.items() if k not in ("grid_ms", "config", "source", "attempts")} for e in events]
    assert timeless(_events(tmp_path / "on")) == timeless(_events(tmp_path / "off"))
    assert {k: v for k, v in a.items() if k not in WALL} == {k: v for k, v in b.items() if k not in WALL}
    assert (tmp_path / "on" / "report.json").read_text() == (tmp_path / "off" / "report.json").read_text()


@pytest.mark.slow
def test_a_mission_through_the_protocol_alone_equals_the_builtin_one(tmp_path: Path) -> None:
    """Same scenario and configuration: the loop reads nothing but the protocol, so every result is the same."""
    scenario = _scenario()
    base = PRESETS["neusis"]
    mine = base.model_copy(update={"environment": "test-protocol-only", "plugins": [HERE]})
    a = MissionRunner(scenario, base, tmp_path / "builtin", cache_dir=str(tmp_path / "c")).run()
    b = MissionRunner(scenario, RunConfig.model_validate(mine.model_dump()), tmp_path / "protocol",
                      cache_dir=str(tmp_path / "c")).run()
    assert a["status"] == b["status"] != "error" and a["frames"] == b["frames"] == 40
    assert {k: v for k, v in a.items() if k not in WALL} == {k: v for k, v in b.items() if k not in WALL}
    assert (tmp_path / "builtin" / "report.json").read_text() == (tmp_path / "protocol" / "report.json").read_text()


def test_oracle_perception_needs_ground_truth(tmp_path: Path) -> None:
    config = RunConfig(perception="oracle", environment="test-protocol-only", plugins=[HERE])
    metrics = MissionRunner(_scenario(5.0), config, tmp_path, cache_dir=str(tmp_path / "c")).run()
    assert metrics["status"] == "error" and "ground truth" in metrics["error"] and "GroundTruth" in metrics["error"]
    for name in ("events.jsonl", "report.json", "metrics.json", "trajectory.png"):
        assert (tmp_path / name).is_file(), name
    assert _events(tmp_path)[-1]["event"] == "end"


def test_a_planner_and_an_observer_registered_in_a_test_file(tmp_path: Path) -> None:
    config = RunConfig(name="mine", perception="oracle", planner="test-most-likely-first",
                       observers=["test-tick-counter"], plugins=[HERE], stop_when_all_reported=False)
    scenario = _scenario(40.0)
    metrics = MissionRunner(scenario, config, tmp_path, cache_dir=str(tmp_path / "c")).run()
    assert metrics["status"] == "time_limit", metrics["error"]
    counted = json.loads((tmp_path / "ticks.json").read_text())
    assert counted["ticks"] == metrics["frames"] == 80
    priors = {a.id: sum(a.priors.values()) for a in scenario.mission.aois}
    assert counted["first"][0] == max(priors, key=lambda a: (priors[a], a))
    plans = [e for e in _events(tmp_path) if e["event"] == "plan"]
    assert plans[0]["trigger"] == START and plans[0]["t"] == 0.0
    reports = [e for e in _events(tmp_path) if e["event"] == "report"]
    triggers = {p["trigger"] for p in plans[1:]}
    assert triggers <= {PLAN_DONE, EOI_REPORTED}
    assert reports and EOI_REPORTED in triggers
    assert {r["t"] for r in reports} <= {p["t"] for p in plans}  # every report tick made a new plan at once


def test_a_planner_replans_when_the_belief_map_moves(tmp_path: Path) -> None:
    config = RunConfig(planner="test-belief-driven", plugins=[HERE], stop_when_all_reported=False)
    metrics = MissionRunner(_scenario(30.0), config, tmp_path, cache_dir=str(tmp_path / "c")).run()
    assert metrics["status"] == "time_limit", metrics["error"]
    plans = [e for e in _events(tmp_path) if e["event"] == "plan"]
    assert plans[0]["trigger"] == START and len(plans) > 1
    assert {p["trigger"] for p in plans[1:]} == {BELIEF_CHANGED}  # the camera's coverage lowers the beliefs


def test_an_unknown_planner_names_the_field_and_the_planners(tmp_path: Path, capsys) -> None:
    (tmp_path / "bad.toml").write_text('preset = "neusis"\nplanner = "spiral"\n')
    with pytest.raises(ConfigError, match=r"bad.toml: planner: unknown planner 'spiral'; planners: belief-greedy, lawnmower, optimised-lawnmower, snac"):
        load_config(str(tmp_path / "bad.toml"))
    assert main(["run", "--seed", "50000", "--config", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "planner: unknown planner 'spiral'" in err and "lawnmower" in err and not (tmp_path / "r").exists()
    (tmp_path / "obs.toml").write_text('observers = ["nope"]\n')
    with pytest.raises(ConfigError, match="observers: unknown observer 'nope'"):
        load_config(str(tmp_path / "obs.toml"))
    (tmp_path / "plug.toml").write_text('plugins = ["no_such_module_xyz"]\n')
    with pytest.raises(ConfigError, match="plugins: cannot import plugin module 'no_such_module_xyz'"):
        load_config(str(tmp_path / "plug.toml"))


# ------------------------------------------------------------------------------------------ pieces

def test_belief_maps_are_immutable_and_compare() -> None:
    a = AOIBeliefs(0.0, {"e": {"x": 0.5, "y": 0.2}}, {"x": 0.0, "y": 0.0})
    b = AOIBeliefs(1.0, {"e": {"x": 0.1, "y": 0.2}, "f": {"y": 0.3}}, {"x": 0.5, "y": 0.0})
    assert a.mass("y") == pytest.approx(0.2) and b.mass("y") == pytest.approx(0.5)
    assert b.max_change(a) == pytest.approx(0.4) and a.max_change(None) == math.inf
    with pytest.raises(TypeError):
        a.p["e"]["x"] = 1.0  # type: ignore[index]


def test_replan_triggers_refuse_a_threshold_outside_0_1() -> None:
    with pytest.raises(ValueError, match="belief_change"):
        ReplanTriggers(belief_change=1.5)
    with pytest.raises(ValueError, match="budget_s"):
        AOIVisit("a", budget_s=-1.0)


points = st.lists(st.tuples(st.floats(-100, 100), st.floats(-100, 100)), min_size=1, max_size=8)


@given(points, st.floats(0, 500))
def test_truncate_keeps_a_prefix_of_the_requested_length(path, length) -> None:
    cut = truncate(path, length)
    total = sum(math.dist(a, b) for a, b in zip(path, path[1:]))
    got = sum(math.dist(a, b) for a, b in zip(cut, cut[1:]))
    assert cut[0] == path[0]
    assert got == pytest.approx(min(length, total), abs=1e-6)
    assert all(np.allclose(p, q) for p, q in zip(cut[:-1], path))


def test_snac_hovers_when_no_aoi_can_be_reached_and_is_not_asked_every_tick(tmp_path: Path) -> None:
    """Seed 50000's nearest AOI is 15 s away: with 8 s left the plan is empty, the UAV hovers, and
    `plan_done` does not ask the planner again on every tick."""
    s = generate_scenario(GeneratorRequest(seed=50000))
    s = s.model_copy(update={"mission": s.mission.model_copy(update={"time_limit_s": 8.0})})
    metrics = MissionRunner(s, PRESETS["oracle"], tmp_path, cache_dir=str(tmp_path / "c")).run()
    assert metrics["status"] == "time_limit" and metrics["frames"] == 16, metrics["error"]
    plans = [e for e in _events(tmp_path) if e["event"] == "plan"]
    assert [(p["trigger"], p["waypoints"]) for p in plans] == [(START, [])]
    assert metrics["path_length_m"] < 1.0
