"""`events.jsonl`: everything that happens in a run, one JSON object per line, flushed as written."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..loop import LoopObserver, Planned, RunEnd, RunStart, Tick


def json_default(v: Any) -> Any:
    """JSON for numpy arrays and scalars."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


class EventLog:
    """JSON Lines, one event per line, flushed as written (a crash loses at most the line being written)."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(path, "w", encoding="utf-8")

    def write(self, event: str, t: float, **data: Any) -> None:
        self._fh.write(json.dumps({"event": event, "t": round(t, 3), **data}, default=json_default) + "\n")
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def _plan_data(planned_plan: Any) -> dict[str, Any]:
    legs: list[str] = []
    for leg in planned_plan.legs:
        if not legs or legs[-1] != leg:
            legs.append(leg)
    return {"waypoints": [[round(v, 2) for v in w] for w in planned_plan.waypoints], "legs": legs}


class EventLogObserver(LoopObserver):
    """Programs, plans (with their trigger), frames, reports, KOZ entries, collisions, errors and the end."""

    def __init__(self, path: Path, config_name: str) -> None:
        self.log = EventLog(path)
        self.config_name = config_name

    def on_start(self, start: RunStart) -> None:
        for e in start.agent.grid.eois.values():
            r = e.record
            self.log.write("program", 0.0, eoi=e.eoi_id, description=e.description.text, key=r.key if r else None,
                           source=r.source if r else None, model=r.model if r else None,
                           attempts=[{"n": a.n, "source": a.source, "error": a.error}
                                     for a in (r.attempts if r else ())])
        self.log.write("plan", 0.0, trigger="start", **_plan_data(start.plan))
        self.log.write("start", 0.0, eois=[e.id for e in start.scenario.mission.eois], config=self.config_name,
                       plan_waypoints=len(start.plan.waypoints))

    def on_tick(self, tick: Tick) -> None:
        step, frame, fo, wm = tick.step, tick.frame, tick.observations, tick.world_model
        for ev in step.koz_events:
            self.log.write("koz", ev.t, koz=ev.koz_id, entered=ev.entered, x=ev.x, y=ev.y)
        for col in step.collisions:
            self.log.write("collision", step.t, x=col.x, y=col.y, z=col.z)
        for eoi, err in fo.errors.items():
            self.log.write("program_error", frame.t, eoi=eoi, error=str(err), fallback=eoi in fo.fallbacks)
        self.log.write("frame", frame.t, index=frame.index, x=round(step.pose.x, 2), y=round(step.pose.y, 2),
                       z=round(step.pose.z, 2), observations=len(fo.observations), objects=len(wm.objects),
                       grid_ms=round(tick.grid_s * 1000, 1))
        for r in tick.reports:
            if r.kind == "withdrawn":
                self.log.write("withdrawn", r.t, eoi=r.eoi_id, object=r.object_id,
                               probability=round(r.probability, 4), report_t=r.evidence.get("withdraws", {}).get("t"))
            else:
                self.log.write("report", r.t, eoi=r.eoi_id, kind=r.kind, x=r.x, y=r.y, z=r.z,
                               probability=round(r.probability, 4), object=r.object_id)

    def on_plan(self, planned: Planned) -> None:
        self.log.write("plan", planned.t, trigger=planned.trigger, **_plan_data(planned.plan))

    def on_end(self, end: RunEnd) -> None:
        try:
            if end.error is not None:
                self.log.write("error", end.t, error=end.error)
            self.log.write("end", end.t, status=end.status, reason=end.reason, error=end.error)
        finally:
            self.log.close()
