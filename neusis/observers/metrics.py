"""`metrics.json`: success, precision/recall/F1 online and offline, search times, path, KOZ violations, timing,
and what the track ids of GRiD's observations did against the true cars (`mission.track_scoring`)."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

from mission import atomic_write_text
from mission.schema import Scenario
from mission.scoring import score_reports
from mission.track_scoring import TrackTally
from mission.world import ResolvedWorld, resolve_world
from grid import summed_seconds
from snac.bound import oracle_search_times

from ..loop import COMPONENTS, LoopObserver, Planned, RunEnd, RunStart, Tick

METRICS_FORMAT = "neusis-metrics/1"
#: Keys of metrics.json that depend on the machine and its load, or on how the loop overlapped its work
#: (`frames_ahead`), not on the flight (comparisons skip them).
MACHINE_KEYS = ("wall_s", "frames_per_s", "component_s", "component_share", "tool_s", "peak_rss_mb", "cpu_s",
                "frames_ahead")


class MetricsObserver(LoopObserver):
    """Follows the flight (path, KOZ entries, collisions, frames, time per component); scores and writes at the end."""

    def __init__(self, path: Path, config_name: str, speed_mps: float) -> None:
        self.path = path
        self.config_name = config_name
        self.speed_mps = speed_mps
        """The UAV's commanded speed, at which the oracle bound flies too."""
        self.wall0 = time.perf_counter()
        self.seconds: dict[str, float] = {c: 0.0 for c in COMPONENTS}
        self.tool_seconds: dict[str, float] = {}
        """Seconds per tool, the frames' programs together (within the `tools` component)."""
        self.path_xy: list[tuple[float, float]] = []
        self.path_m = 0.0
        self.koz_entries: list[dict[str, Any]] = []
        self.collisions = 0
        self.metrics: dict[str, Any] | None = None
        self.world: ResolvedWorld | None = None
        """The scenario's world, resolved at the start (so that the end, perhaps after a signal, is quick)."""
        self.tracks: TrackTally | None = None

    def on_start(self, start: RunStart) -> None:
        self.world = resolve_world(start.scenario)
        self.tracks = TrackTally([c.centre for c in self.world.cars])
        self.seconds = summed_seconds([self.seconds, start.seconds])
        self.path_xy.append((start.pose.x, start.pose.y))

    def on_tick(self, tick: Tick) -> None:
        self.seconds = summed_seconds([self.seconds, tick.seconds])
        self.tool_seconds = summed_seconds([self.tool_seconds, tick.observations.tool_seconds])
        p = tick.step.pose
        self.path_m += math.dist(self.path_xy[-1], (p.x, p.y))
        self.path_xy.append((p.x, p.y))
        self.koz_entries += [{"koz": ev.koz_id, "t": ev.t, "x": ev.x, "y": ev.y}
                             for ev in tick.step.koz_events if ev.entered]
        self.collisions += len(tick.step.collisions)
        if self.tracks is not None:
            obs = tick.observations.observations
            self.tracks.add([o.point.xyz for o in obs], [o.track_id for o in obs])

    def on_plan(self, planned: Planned) -> None:
        self.seconds = summed_seconds([self.seconds, {"planning": planned.seconds}])

    def on_end(self, end: RunEnd) -> None:
        self.metrics = mission_metrics(end.scenario, self.config_name, end, self.path_m, self.koz_entries,
                                       self.collisions, self.seconds, time.perf_counter() - self.wall0,
                                       self.speed_mps, self.world,
                                       self.tracks.counts().document() if self.tracks is not None else None,
                                       self.tool_seconds)
        atomic_write_text(self.path, json.dumps(self.metrics, indent=2) + "\n")


def mission_metrics(scenario: Scenario, config_name: str, end: RunEnd, path_m: float, koz: list[dict[str, Any]],
                    collisions: int, seconds: dict[str, float], wall_s: float,
                    speed_mps: float, world: ResolvedWorld | None = None,
                    tracking: dict[str, Any] | None = None,
                    tool_seconds: dict[str, float] | None = None) -> dict[str, Any]:
    """The metrics document of a run (scored against the scenario's truth when it has one for every EOI);
    `world` is the scenario's resolved world when the caller has it, `tracking` the track-id figures
    (`mission.track_scoring.TrackCounts.document`) when it followed the flight, `speed_mps` the UAV's
    commanded speed (the oracle bound's), `tool_seconds` the seconds per tool of the frames' programs."""
    n = len(scenario.mission.eois)
    total = sum(seconds.values())
    base = {"format": METRICS_FORMAT, "status": end.status, "error": end.error, "config": config_name,
            "scenario_seed": scenario.world.seed, "weather": scenario.world.weather,
            "time_of_day": scenario.world.time_of_day, "eois": n, "mission_time_s": round(end.t, 2),
            "frames": end.frames, "path_length_m": round(path_m, 1), "koz_violations": len(koz), "koz_entries": koz,
            "collisions": collisions, "wall_s": round(wall_s, 2),
            "frames_per_s": round(end.frames / end.loop_s, 2) if end.loop_s > 0 else 0.0,
            "component_s": {k: round(v, 2) for k, v in seconds.items()},
            "component_share": {k: round(v / total, 3) if total else 0.0 for k, v in seconds.items()},
            "tool_s": {k: round(v, 2) for k, v in sorted((tool_seconds or {}).items())},
            "peak_rss_mb": dict(end.peak_rss_mb), "cpu_s": dict(end.cpu_s), "frames_ahead": _frames_ahead(end),
            "tracking": tracking}
    if any(e.id not in scenario.truth for e in scenario.mission.eois):
        return {**base, "scored": False, "success_rate": None, "online": None, "offline": None,
                "search_time_s": [None] * max(4, n), "found": None}
    world = world or resolve_world(scenario)  # once, for both scores and the bound
    on = score_reports(scenario, [r.to_eoi_report() for r in end.online], world)
    off = score_reports(scenario, [r.to_eoi_report() for r in end.offline], world)
    taken_back = score_reports(scenario, [r.to_eoi_report() for r in end.withdrawn], world)
    times = on.search_times()
    return {
        **base, "scored": True,
        "success_rate": on.success_rate,
        "online": {"precision": on.precision, "recall": on.recall, "f1": on.f1, "reports": on.n_reports,
                   "correct": on.n_correct_reports, "withdrawn": taken_back.n_reports,
                   "withdrawn_correct": taken_back.n_correct_reports},
        "offline": {"precision": off.precision, "recall": off.recall, "f1": off.f1, "reports": off.n_reports,
                    "correct": off.n_correct_reports, "success_rate": off.success_rate},
        "search_time_s": [times[i] if i < len(times) else None for i in range(max(4, n))],
        "oracle_search_time_s": oracle_bound(scenario, world, end, speed_mps),
        "found": on.found,
    }


def _frames_ahead(end: RunEnd) -> dict[str, int]:
    """Frames GRiD started ahead of the loop's decision (`Grid.run_ahead`), how many a new plan undid, and how
    many reached the tools earlier still (`Grid.prefetch`)."""
    if end.agent is None:
        return {"run": 0, "undone": 0, "prefetched": 0}
    sandbox = end.agent.grid.sandbox
    run, undone = sandbox.frames_ahead
    return {"run": run, "undone": undone, "prefetched": sandbox.frames_prefetched}


def oracle_bound(scenario: Scenario, world: ResolvedWorld, end: RunEnd,
                 speed_mps: float) -> list[float | None] | None:
    """The shortest flight's times to within camera reach of the 1st..k-th EOI (`snac.bound`), or None
    when the run has no agent or footprint to measure it with."""
    agent = end.agent
    if agent is None or agent.footprint is None:
        return None
    cars = [world.car(scenario.truth[e.id]).centre for e in scenario.mission.eois]
    m = scenario.mission
    times = oracle_search_times((m.start.x, m.start.y), [(c[0], c[1]) for c in cars], agent.navigator,
                                agent.footprint.ground_reach_m, speed_mps)
    return [round(t, 2) if math.isfinite(t) else None for t in times]

