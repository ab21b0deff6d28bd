"""A mission as a Rerun recording (`.rrd`), to scrub through in the Rerun viewer: an observer of the loop.

Entities (timelines `frame`, the frame's index, and `sim_time`, the simulated seconds):
  world/aois, world/kozs           the mission's polygons on the ground (static)
  world/uav, world/trajectory      the UAV's position and its path so far
  world/camera                     the camera's pose and pinhole (x right, y down, z forward)
  world/camera/image               the RGB frame (JPEG), with world/camera/image/detections: GRiD's boxes
                                   labelled with what the classifiers read and the track id
  world/camera/depth               planar depth (16-bit PNG, millimetres; no return is 0)
  world/observations               this frame's 3D observations, labelled with their best P(match)
  world/reports                    the standing online reports (withdrawn ones leave), labelled EOI and P
  world/plan                       the plan being flown, as a line through its waypoints
  belief/<eoi>/<aoi>               P(EOI in AOI) from the world model's belief map, one series each
  events                           reports, withdrawals, plans and the end, as a text log
Needs `rerun-sdk` (the `rerun` extra); the recording stream is this observer's own, never the global one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..loop import LoopObserver, Planned, RunEnd, RunStart, Tick
from ..loss_analysis import top_label
from . import ObserverContext, observer

#: The JPEG quality of the logged frames (the frames themselves are lossless in a recorded dataset).
JPEG_QUALITY = 90


class RerunUnavailable(RuntimeError):
    """`rerun-sdk` is not installed: the message says how to get it."""


def _rerun() -> Any:
    try:
        import rerun
    except ImportError as exc:
        raise RerunUnavailable("a Rerun recording needs the `rerun-sdk` package: pip install -e '.[rerun]' "
                               f"({exc})") from exc
    return rerun


def _closed(polygon: Any) -> list[list[float]]:
    pts = [[float(x), float(y), 0.0] for x, y in polygon]
    return pts + pts[:1]


class RerunRecorder(LoopObserver):
    """Logs every tick, plan and report of a mission to a Rerun recording file at `path`."""

    def __init__(self, path: Path, application_id: str = "neusis") -> None:
        self.rr = _rerun()
        self.path = Path(path)
        if self.path.suffix != ".rrd":
            raise ValueError(f"--rerun: {self.path} must end in .rrd")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = self.rr.RecordingStream(application_id, make_default=False, make_thread_default=False)
        self.rec.save(str(self.path))
        self._trail: list[list[float]] = []
        self._standing: dict[str, Any] = {}

    def _time(self, t: float, frame: int | None = None) -> None:
        self.rec.set_time("sim_time", duration=float(t))
        if frame is not None:
            self.rec.set_time("frame", sequence=int(frame))

    def _text(self, text: str, level: str = "INFO") -> None:
        self.rec.log("events", self.rr.TextLog(text, level=level))

    def on_start(self, start: RunStart) -> None:
        rr, m = self.rr, start.scenario.mission
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.rec.log("world/aois", rr.LineStrips3D([_closed(a.polygon) for a in m.aois], colors=[80, 160, 255],
                                                   labels=[a.id for a in m.aois]), static=True)
        if m.kozs:
            self.rec.log("world/kozs", rr.LineStrips3D([_closed(k.polygon) for k in m.kozs], colors=[230, 40, 40],
                                                       labels=[k.id for k in m.kozs]), static=True)
        self._time(0.0)
        self._text(f"mission: {len(m.eois)} EOIs (" + "; ".join(f"{e.id}: {e.description}" for e in m.eois) +
                   f"), {len(m.aois)} AOIs, {len(m.kozs)} KOZs, {m.time_limit_s:g} s")
        self._plan(start.plan, "start")

    def _plan(self, plan: Any, trigger: str) -> None:
        if plan.waypoints:
            self.rec.log("world/plan", self.rr.LineStrips3D([[list(w) for w in plan.waypoints]], colors=[255, 200, 0]))
        else:
            self.rec.log("world/plan", self.rr.Clear(recursive=False))
        self._text(f"plan ({trigger}): {len(plan.waypoints)} waypoints, AOIs {', '.join(plan.aois()) or 'none'}")

    def on_plan(self, planned: Planned) -> None:
        self._time(planned.t)
        self._plan(planned.plan, planned.trigger)

    def on_tick(self, tick: Tick) -> None:
        rr, f = self.rr, tick.frame
        self._time(f.t, f.index)
        pos = [float(f.pose.x), float(f.pose.y), float(f.pose.z)]
        self._trail.append(pos)
        self.rec.log("world/uav", rr.Points3D([pos], radii=1.5, colors=[255, 255, 255]))
        self.rec.log("world/trajectory", rr.LineStrips3D([self._trail], colors=[200, 200, 200]))
        k = f.intrinsics
        self.rec.log("world/camera", rr.Transform3D(translation=f.camera.position, mat3x3=f.camera.rotation),
                     rr.Pinhole(focal_length=[k.fx, k.fy], principal_point=[k.cx, k.cy],
                                resolution=[k.width, k.height], camera_xyz=rr.ViewCoordinates.RDF))
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(f.rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if ok:
            self.rec.log("world/camera/image", rr.EncodedImage(contents=jpeg.tobytes(), media_type="image/jpeg"))
        mm = np.where(np.isfinite(f.depth), np.clip(f.depth * 1000.0, 0, 65535), 0).astype(np.uint16)
        ok, png = cv2.imencode(".png", mm)
        if ok:
            self.rec.log("world/camera/depth", rr.EncodedDepthImage(blob=png.tobytes(), media_type="image/png",
                                                                    meter=1000.0))
        obs = tick.observations.observations
        boxes = [list(o.detection.box) for o in obs]
        labels = [_label(o) for o in obs]
        self.rec.log("world/camera/image/detections",
                     rr.Boxes2D(array=boxes, array_format=rr.Box2DFormat.XYXY, labels=labels) if obs else rr.Clear(
                         recursive=False))
        points = [[float(v) for v in o.point.xyz] for o in obs if o.point is not None]
        self.rec.log("world/observations", rr.Points3D(points, labels=[lab for o, lab in zip(obs, labels)
                                                                       if o.point is not None], radii=0.6,
                                                       colors=[0, 220, 120]) if points else rr.Clear(recursive=False))
        for r in tick.reports:
            if r.kind == "withdrawn":
                self._standing.pop(r.eoi_id, None)
                self._text(f"withdrawn: {r.eoi_id} (object {r.object_id}, P(match) {r.probability:.2f})", "WARN")
            elif r.kind in ("online", "update"):
                self._standing[r.eoi_id] = r
                self._text(f"report: {r.eoi_id} at ({r.x:.1f}, {r.y:.1f}), object {r.object_id}, "
                           f"P(match) {r.probability:.2f}")
        if tick.reports:
            self._log_reports()
        beliefs = tick.world_model.belief_map()
        for eoi, per_aoi in beliefs.p.items():
            for aoi, p in per_aoi.items():
                self.rec.log(f"belief/{eoi}/{aoi}", rr.Scalars(float(p)))

    def _log_reports(self) -> None:
        rs = list(self._standing.values())
        if rs:
            self.rec.log("world/reports", self.rr.Points3D([[r.x, r.y, r.z] for r in rs], radii=2.0,
                                                           colors=[255, 60, 200],
                                                           labels=[f"{r.eoi_id} P={r.probability:.2f}" for r in rs]))
        else:
            self.rec.log("world/reports", self.rr.Clear(recursive=False))

    def on_end(self, end: RunEnd) -> None:
        self._time(end.t)
        self._text(f"end: {end.status}" + (f" ({end.reason})" if end.reason else "") +
                   f"; {len(end.offline)} offline reports", "ERROR" if end.status == "error" else "INFO")
        self.rec.flush()
        self.rec.disconnect()


def _label(o: Any) -> str:
    """A detection's label: the classifiers' best colour and type, the track id, the best P(match)."""
    parts = [o.detection.label]
    if o.colors:
        parts.append(top_label(o.colors))
    if o.types:
        parts.append(top_label(o.types))
    if o.track_id is not None:
        parts.append(f"#{o.track_id}")
    if o.matches:
        eoi = top_label(o.matches)
        parts.append(f"{eoi} {o.matches[eoi]:.2f}")
    return " ".join(parts)


@observer("rerun")
def rerun_observer(context: ObserverContext) -> RerunRecorder:
    """A Rerun recording of the mission as recording.rrd in the run directory (`rerun-sdk`)."""
    return RerunRecorder(context.out / "recording.rrd")


def recording_entities(path: Path) -> dict[str, int]:
    """A recording file's entity paths and how many rows each holds (static ones count 1), read back with
    `rerun.chunk.RrdReader`."""
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(str(path)).stream():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return dict(sorted(rows.items()))
