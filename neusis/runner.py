"""The mission runner: owns simulated time and closes the loop environment -> GRiD -> world model -> planner.

Each camera tick (1 / camera_hz s of simulated time): step the environment, take the frame, run
GRiD's programs on it, update the world model (observations and the ground seen), emit reports,
replan when the plan is done, until the time limit or every EOI is reported. Everything that
happens is appended to `events.jsonl` as it happens; `report.json` is rewritten (atomically) at
every report; the final files are written on the way out, also after Ctrl-C or SIGTERM.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import cv2
import numpy as np

from grid import FrameObservations, Grid
from mission import atomic_write_text, scenario_json
from mission.io import atomic_write_bytes
from mission.frame import Frame
from mission.schema import Scenario
from mission.scoring import score_reports
from reasoner import ProgramCache, Reasoner, Sandbox
from reasoner.clients import make_client
from sim import BuiltinSimulator, FlyPath, Hover, SimConfig
from snac import LawnmowerPlanner, Navigator, Plan, swath_width
from tools import Registry, ToolResources
from worldmodel import Report, WorldKnowledge, WorldModel
from worldmodel.reports import reports_document

from .run_config import RunConfig

COMPONENTS = ("render", "tools", "sandbox", "world_model", "planning")


def _time(sim: BuiltinSimulator) -> float:
    """Simulated time, 0 when the simulator never started."""
    try:
        return float(sim.time_s)
    except Exception:  # noqa: BLE001 - not reset yet
        return 0.0


class EventLog:
    """JSON Lines, one event per line, flushed as written (a crash loses at most the line being written)."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(path, "w", encoding="utf-8")

    def write(self, event: str, t: float, **data: Any) -> None:
        self._fh.write(json.dumps({"event": event, "t": round(t, 3), **data}, default=_json_default) + "\n")
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def _json_default(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")


@dataclass
class _Timer:
    seconds: dict[str, float] = field(default_factory=lambda: {c: 0.0 for c in COMPONENTS})

    def add(self, name: str, s: float) -> None:
        self.seconds[name] = self.seconds.get(name, 0.0) + s


@dataclass
class _Sheet:
    """Annotated thumbnails for the contact sheet: one every `every_s`, plus every frame with a new report."""

    every_s: float
    tiles: list[tuple[float, np.ndarray, str]] = field(default_factory=list)
    next_t: float = 0.0
    max_tiles: int = 16

    def offer(self, frame: Frame, fo: FrameObservations, reports: list[Report], wm: WorldModel) -> None:
        if frame.t + 1e-9 < self.next_t and not reports:
            return
        if len(self.tiles) >= self.max_tiles and not reports:
            return
        self.next_t = frame.t + self.every_s
        img = np.ascontiguousarray(frame.rgb.copy())
        for o in fo.observations:
            best = max(o.matches.values(), default=0.0)
            colour = (255, 60, 60) if best >= wm.config.report_threshold else (60, 220, 60)
            x0, y0, x1, y1 = (int(round(v)) for v in o.detection.box)
            cv2.rectangle(img, (x0, y0), (x1, y1), colour, 1)
            label = f"{o.track_id if o.track_id is not None else '-'} {best:.2f}"
            cv2.putText(img, label, (x0, max(y0 - 2, 8)), cv2.FONT_HERSHEY_SIMPLEX, 0.3, colour, 1, cv2.LINE_AA)
        caption = f"t={frame.t:5.1f}s  {len(fo.observations)} obs" + (
            "  REPORT " + ",".join(r.eoi_id for r in reports) if reports else "")
        self.tiles.append((frame.t, img, caption))
        if len(self.tiles) > self.max_tiles:  # keep report frames, drop the oldest plain one
            plain = [i for i, t in enumerate(self.tiles) if "REPORT" not in t[2]]
            self.tiles.pop(plain[0] if plain else 0)

    def write(self, path: Path) -> Path | None:
        if not self.tiles:
            return None
        h, w = self.tiles[0][1].shape[:2]
        cols = 4
        rows = math.ceil(len(self.tiles) / cols)
        sheet = np.full((rows * (h + 14), cols * w, 3), 255, dtype=np.uint8)
        for i, (_, img, caption) in enumerate(self.tiles):
            r, c = divmod(i, cols)
            y, x = r * (h + 14), c * w
            sheet[y:y + h, x:x + w] = img
            cv2.putText(sheet, caption, (x + 3, y + h + 11), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
        ok, png = cv2.imencode(".png", cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
        if not ok:
            return None
        atomic_write_bytes(path, png.tobytes())
        return path


class MissionRunner:
    """One mission in the built-in simulator with one configuration; `run()` returns the metrics."""

    def __init__(self, scenario: Scenario, config: RunConfig, out: Path, cache_dir: str | None = None,
                 progress: TextIO | None = None, should_stop: Callable[[], bool] | None = None) -> None:
        self.scenario = scenario
        self.config = config
        self.out = out
        self.cache_dir = cache_dir
        self.progress = progress
        self._external_stop = should_stop
        self._stop_reason: str | None = None

    # --------------------------------------------------------------------------------- signals
    def _install_signals(self) -> dict[int, Any]:
        if threading.current_thread() is not threading.main_thread():
            return {}
        old = {}

        def handler(signum: int, _frame: Any) -> None:
            if self._stop_reason is not None:  # a second signal: stop now, even in the middle of a step
                raise KeyboardInterrupt
            self._stop_reason = signal.Signals(signum).name

        for s in (signal.SIGINT, signal.SIGTERM):
            old[s] = signal.signal(s, handler)
        return old

    def _stopped(self) -> bool:
        if self._stop_reason is None and self._external_stop is not None and self._external_stop():
            self._stop_reason = "stopped"
        return self._stop_reason is not None

    # ------------------------------------------------------------------------------------- run
    def run(self) -> dict[str, Any]:
        """Fly the mission; write the run directory; return the metrics."""
        c = self.config
        m = self.scenario.mission
        self.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.out / "scenario.json", scenario_json(self.scenario))
        atomic_write_text(self.out / "config.json", c.model_dump_json(indent=2) + "\n")
        events = EventLog(self.out / "events.jsonl")
        timer = _Timer()
        wall0 = time.perf_counter()
        old_signals = self._install_signals()
        sim = BuiltinSimulator(SimConfig(width=c.width, height=c.height, segmentation=c.perception == "oracle"))
        sandbox: Sandbox | None = None
        wm: WorldModel | None = None
        path_xy: list[tuple[float, float]] = []
        path_len = 0.0
        koz_entries: list[dict[str, Any]] = []
        collisions = 0
        frames = 0
        sheet = _Sheet(every_s=max(m.time_limit_s / 12, 1.0))
        status = "running"
        error: str | None = None
        loop_s = [0.0]  # wall time of the mission loop alone (frames/s)
        try:
            t0 = time.perf_counter()
            frame = sim.reset(self.scenario)
            timer.add("render", time.perf_counter() - t0)
            resources = self._resources(sim)
            sandbox = Sandbox(c.tool_config(), resources, c.sandbox)
            registry = Registry.discover()
            cache = ProgramCache(self.cache_dir)
            client = make_client(c.llm, sorted(registry.tools))
            reasoner = Reasoner(registry, client, cache, checker=lambda p, q: sandbox.trial(p, q).error)
            grid = Grid.for_descriptions([(e.id, e.description) for e in m.eois], reasoner, sandbox)
            for e in grid.eois.values():
                r = e.record
                events.write("program", 0.0, eoi=e.eoi_id, description=e.description.text, key=r.key if r else None,
                             source=r.source if r else None, model=r.model if r else None,
                             attempts=[{"n": a.n, "source": a.source, "error": a.error} for a in (r.attempts if r else ())])
            wm = WorldModel(m, WorldKnowledge.from_scenario(self.scenario, sim.prior_maps()), c.worldmodel_config())
            t0 = time.perf_counter()
            navigator = Navigator([k.polygon for k in m.kozs], margin_m=c.koz_margin_m)
            planner = LawnmowerPlanner(m, navigator, swath_width(m.altitude_m, sim.config.hfov_deg,
                                                                 sim.config.gimbal_pitch_deg, c.swath_overlap),
                                       np.random.default_rng(c.seed))
            plan = self._command(sim, planner, events, (m.start.x, m.start.y))
            timer.add("planning", time.perf_counter() - t0)
            pose = sim.pose()
            path_xy.append((pose.x, pose.y))
            dt = 1.0 / c.camera_hz
            loop_start = time.perf_counter()
            events.write("start", 0.0, eois=[e.id for e in m.eois], config=c.name, plan_waypoints=len(plan.waypoints))
            while sim.time_s + 1e-9 < m.time_limit_s and not self._stopped():
                t0 = time.perf_counter()
                step = sim.step(min(dt, m.time_limit_s - sim.time_s))
                frame = sim.frame()
                timer.add("render", time.perf_counter() - t0)
                frames += 1
                path_len += math.dist(path_xy[-1], (step.pose.x, step.pose.y))
                path_xy.append((step.pose.x, step.pose.y))
                for ev in step.koz_events:
                    if ev.entered:
                        koz_entries.append({"koz": ev.koz_id, "t": ev.t, "x": ev.x, "y": ev.y})
                    events.write("koz", ev.t, koz=ev.koz_id, entered=ev.entered, x=ev.x, y=ev.y)
                for col in step.collisions:
                    collisions += 1
                    events.write("collision", step.t, **{k: v for k, v in col.__dict__.items() if k != "t"})
                t0 = time.perf_counter()
                fo = grid.process(frame)
                g = time.perf_counter() - t0
                inner = sum(fo.program_seconds.values())
                timer.add("tools", inner)
                timer.add("sandbox", max(g - inner, 0.0))
                for eoi, err in fo.errors.items():
                    events.write("program_error", frame.t, eoi=eoi, error=str(err), fallback=eoi in fo.fallbacks)
                t0 = time.perf_counter()
                cells = wm.coverage.cells_seen_in(frame)
                reports = wm.update(fo, cells)
                timer.add("world_model", time.perf_counter() - t0)
                events.write("frame", frame.t, index=frame.index, x=round(step.pose.x, 2), y=round(step.pose.y, 2),
                             z=round(step.pose.z, 2), observations=len(fo.observations),
                             objects=len(wm.objects), grid_ms=round(g * 1000, 1))
                for r in reports:
                    events.write("report", r.t, eoi=r.eoi_id, kind=r.kind, x=r.x, y=r.y, z=r.z,
                                 probability=round(r.probability, 4), object=r.object_id)
                if reports:
                    self._write_reports(wm, wm.online, [])
                sheet.offer(frame, fo, reports, wm)
                if c.stop_when_all_reported and {r.eoi_id for r in wm.online} >= {e.id for e in m.eois}:
                    status = "all_reported"
                    break
                if step.idle:
                    t0 = time.perf_counter()
                    plan = self._command(sim, planner, events, (step.pose.x, step.pose.y))
                    timer.add("planning", time.perf_counter() - t0)
                self._progress(sim.time_s, m.time_limit_s, wm, wall0)
                loop_s[0] = time.perf_counter() - loop_start
            if status == "running":
                status = "interrupted" if self._stop_reason else "time_limit"
        except Exception as exc:  # noqa: BLE001 - the run directory must say what happened
            status, error = "error", f"{type(exc).__name__}: {exc}"
            events.write("error", _time(sim), error=error)
        except KeyboardInterrupt:
            status = "interrupted"
        finally:
            try:
                for s, h in old_signals.items():
                    signal.signal(s, h)
                if self.progress:
                    self.progress.write("\n")
                t_end = _time(sim)
                offline = wm.offline_reports() if wm is not None else []
                online = list(wm.online) if wm is not None else []
                self._write_reports(wm, online, offline)
                metrics = self._metrics(online, offline, status, error, t_end, frames, path_len, koz_entries,
                                        collisions, timer, time.perf_counter() - wall0, loop_s[0])
                atomic_write_text(self.out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
                events.write("end", t_end, status=status, reason=self._stop_reason, error=error)
                events.close()
                self._pictures(path_xy, online, offline, sheet, metrics)
            finally:
                if sandbox is not None:
                    sandbox.close()
                sim.close()
        return metrics

    # ------------------------------------------------------------------------------- helpers
    def _resources(self, sim: BuiltinSimulator) -> ToolResources:
        if self.config.perception != "oracle":
            return ToolResources()
        from .perception_eval import oracle_resources

        return oracle_resources(sim)

    def _command(self, sim: BuiltinSimulator, planner: LawnmowerPlanner, events: EventLog,
                 position: tuple[float, float]) -> Plan:
        plan = planner.plan(position)
        if plan.waypoints:
            sim.command(FlyPath(waypoints=tuple(plan.waypoints), speed_mps=self.config.speed_mps))
        else:
            sim.command(Hover())
        legs: list[str] = []
        for leg in plan.legs:
            if not legs or legs[-1] != leg:
                legs.append(leg)
        events.write("plan", sim.time_s, waypoints=[list(map(lambda v: round(v, 2), w)) for w in plan.waypoints],
                     legs=legs)
        return plan

    def _write_reports(self, wm: WorldModel | None, online: list[Report], offline: list[Report]) -> None:
        doc = reports_document(online, offline, {"scenario_seed": self.scenario.world.seed, "config": self.config.name})
        atomic_write_text(self.out / "report.json", json.dumps(doc, indent=1, default=_json_default) + "\n")

    def _progress(self, t: float, limit: float, wm: WorldModel, wall0: float) -> None:
        if not self.progress:
            return
        n = len(self.scenario.mission.eois)
        found = len({r.eoi_id for r in wm.online})
        width = 30
        done = int(width * t / limit)
        self.progress.write(f"\r[{'#' * done}{'.' * (width - done)}] t {t:5.1f}/{limit:g} s  EOIs reported "
                            f"{found}/{n}  objects {len(wm.objects):3d}  wall {time.perf_counter() - wall0:5.1f} s")
        self.progress.flush()

    def _metrics(self, online: list[Report], offline: list[Report], status: str, error: str | None, t_end: float,
                 frames: int, path_len: float, koz: list[dict[str, Any]], collisions: int, timer: _Timer,
                 wall: float, loop_s: float) -> dict[str, Any]:
        n = len(self.scenario.mission.eois)
        total = sum(timer.seconds.values())
        base = {"format": "neusis-metrics/1", "status": status, "error": error, "config": self.config.name,
                "scenario_seed": self.scenario.world.seed, "weather": self.scenario.world.weather,
                "time_of_day": self.scenario.world.time_of_day, "eois": n, "mission_time_s": round(t_end, 2),
                "frames": frames, "path_length_m": round(path_len, 1), "koz_violations": len(koz), "koz_entries": koz,
                "collisions": collisions, "wall_s": round(wall, 2),
                "frames_per_s": round(frames / loop_s, 2) if loop_s > 0 else 0.0,
                "component_s": {k: round(v, 2) for k, v in timer.seconds.items()},
                "component_share": {k: round(v / total, 3) if total else 0.0 for k, v in timer.seconds.items()}}
        if any(e.id not in self.scenario.truth for e in self.scenario.mission.eois):
            return {**base, "scored": False, "success_rate": None, "online": None, "offline": None,
                    "search_time_s": [None] * max(4, n), "found": None}
        on = score_reports(self.scenario, [r.to_eoi_report() for r in online])
        off = score_reports(self.scenario, [r.to_eoi_report() for r in offline])
        times = on.search_times()
        return {
            **base, "scored": True,
            "success_rate": on.success_rate,
            "online": {"precision": on.precision, "recall": on.recall, "f1": on.f1, "reports": on.n_reports,
                       "correct": on.n_correct_reports},
            "offline": {"precision": off.precision, "recall": off.recall, "f1": off.f1, "reports": off.n_reports,
                        "correct": off.n_correct_reports, "success_rate": off.success_rate},
            "search_time_s": [times[i] if i < len(times) else None for i in range(max(4, n))],
            "found": on.found,
        }

    def _pictures(self, path_xy: list[tuple[float, float]], online: list[Report], offline: list[Report],
                  sheet: _Sheet, metrics: dict[str, Any]) -> None:
        try:
            from .bev_plot import draw_scenario

            def overlay(ax: Any, colors: dict[str, Any]) -> None:
                if len(path_xy) > 1:
                    xs, ys = zip(*path_xy)
                    ax.plot(xs, ys, color="#1f3fbf", lw=1.3, alpha=0.85, zorder=40, label="flight path")
                for r in online:
                    ax.plot(r.x, r.y, marker="o", ms=8, mfc=colors.get(r.eoi_id, "red"), mec="black", mew=0.8,
                            zorder=45, ls="none")
                    ax.annotate(f"{r.eoi_id}@{r.t:.0f}s", (r.x, r.y), xytext=(5, 5), textcoords="offset points",
                                fontsize=6.5, zorder=46)
                for r in offline:
                    ax.plot(r.x, r.y, marker="*", ms=13, mfc=colors.get(r.eoi_id, "red"), mec="black", mew=0.8,
                            zorder=47, ls="none")

            scored = (f"success {metrics['success_rate']:.2f}, online F1 {metrics['online']['f1']:.2f}, "
                      if metrics.get("scored") else "")
            draw_scenario(self.scenario, self.out / "trajectory.png", show_truth=bool(metrics.get("scored")),
                          overlay=overlay,
                          title_extra=f"\nrun '{self.config.name}': {scored}{metrics['koz_violations']} KOZ violations; "
                                      f"path blue, reports \u25cf online / \u2605 offline, true cars ringed")
            sheet.write(self.out / "frames.png")
        except Exception as exc:  # noqa: BLE001 - pictures must never cost the run its other files
            print(f"neusis: warning: could not draw the pictures: {exc}", file=sys.stderr)
