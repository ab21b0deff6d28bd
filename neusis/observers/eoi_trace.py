"""`eois.json`: each EOI's true car followed through the pipeline, and the stage that lost it (`neusis.loss_analysis`).

Written only for scenarios with ground truth for every EOI; it reads the truth and the frames the agent saw
and changes nothing the agent sees.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from mission import atomic_write_text
from mission.camera import project
from mission.descriptions import parse_description
from mission.scoring import MATCH_RADIUS_M, score_reports
from mission.track_scoring import TRACK_MATCH_RADIUS_M
from mission.world import ResolvedWorld, resolve_world

from ..loop import LoopObserver, RunEnd, RunStart, Tick
from ..loss_analysis import BOX_MARGIN_PX, MIN_APPARENT_PX, OCCLUSION_SLACK_M, EOITrace, Stage, loss_stage, top_label
from ..reliability import match_pairs

EOIS_FORMAT = "neusis-eois/1"


class EOITraceObserver(LoopObserver):
    """Follows every EOI's true car (in view, detected, attributes, position) and writes `eois.json` at the end."""

    def __init__(self, path: Path, report_threshold: float) -> None:
        self.path = path
        self.report_threshold = report_threshold
        self.traces: dict[str, EOITrace] = {}
        self.centres: dict[str, np.ndarray] = {}
        self.lengths: dict[str, float] = {}
        self.samples: dict[str, np.ndarray] = {}
        """Per EOI: its car's box centre and roof corners, the points whose view counts."""
        self.peak: dict[tuple[str, int], float] = {}
        self.world: ResolvedWorld | None = None

    def on_start(self, start: RunStart) -> None:
        s = start.scenario
        if any(e.id not in s.truth for e in s.mission.eois):
            return
        world = self.world = resolve_world(s)
        for e in s.mission.eois:
            car = world.car(s.truth[e.id])
            self.traces[e.id] = EOITrace(e.id, e.description, car.id, car.color, car.type)
            self.centres[e.id] = np.array(car.centre, dtype=np.float64)
            self.lengths[e.id] = float(car.dimensions[0])
            roof = [(x, y, car.dimensions[2]) for x, y in car.footprint().exterior.coords[:-1]]
            self.samples[e.id] = np.array([car.centre, *roof], dtype=np.float64)

    def on_tick(self, tick: Tick) -> None:
        if not self.traces:
            return
        frame = tick.frame
        k = frame.intrinsics
        cam = frame.camera  # seen from the true pose: with a navigation error the frame's camera is the estimate
        if tick.step.true_pose is not None:
            cam = cam.carried(tick.step.pose, tick.step.true_pose)
        obs = tick.observations.observations
        for eoi, trace in self.traces.items():
            c = self.centres[eoi]
            pts = self.samples[eoi]
            uv, ok = project(cam, k, pts, min_depth=0.5)
            z = cam.world_to_camera(pts)[:, 2]
            if not ok.any() or k.fx * self.lengths[eoi] / float(z[ok].min()) < MIN_APPARENT_PX:
                continue
            u, v = uv[:, 0], uv[:, 1]
            ok &= (u >= 0) & (u < k.width) & (v >= 0) & (v < k.height)
            seen = []
            for i in np.flatnonzero(ok):
                depth = float(frame.depth[int(v[i]), int(u[i])])
                if not math.isfinite(depth) or depth >= z[i] - OCCLUSION_SLACK_M:  # nothing nearer covers it
                    seen.append((float(u[i]), float(v[i])))
            if not seen:
                continue
            trace.frames_in_view += 1
            if trace.first_in_view_t is None:
                trace.first_in_view_t = frame.t
            m = BOX_MARGIN_PX
            hits = [o for o in obs
                    if any(o.detection.box[0] - m <= a < o.detection.box[2] + m and
                           o.detection.box[1] - m <= b < o.detection.box[3] + m for a, b in seen)
                    or float(np.linalg.norm(o.point.xyz - c)) <= TRACK_MATCH_RADIUS_M]
            if not hits:
                continue
            trace.frames_detected += 1
            if trace.first_detected_t is None:
                trace.first_detected_t = frame.t
            for o in hits:
                for votes, labels in ((trace.colours, o.colors), (trace.types, o.types)):
                    top = top_label(labels)
                    if top is not None:
                        votes[top] = votes.get(top, 0) + 1
                err = float(np.linalg.norm(o.point.xyz - c))
                trace.position_errors_m.append(round(err, 2))
                if err <= MATCH_RADIUS_M and eoi in o.matches:  # a look on the car, as a report would score it
                    p = round(float(o.matches[eoi]), 4)
                    trace.looks_peak_p_match = max(p, trace.looks_peak_p_match or 0.0)
        wm = tick.world_model
        objects = list(wm.objects.values())
        if not objects:
            return
        where = np.array([o.position for o in objects], dtype=np.float64)
        for eoi in self.traces:  # the peak P(match) of the objects near each car, for "reported too late"
            for i in np.flatnonzero(np.linalg.norm(where - self.centres[eoi], axis=1) <= MATCH_RADIUS_M):
                obj = objects[int(i)]
                key = (eoi, obj.id)
                self.peak[key] = max(self.peak.get(key, 0.0), wm.match(obj, eoi)[0])

    def on_end(self, end: RunEnd) -> None:
        if not self.traces:
            return
        online = score_reports(end.scenario, [r.to_eoi_report() for r in end.online])
        offline = {r.eoi_id: r for r in end.offline}
        wm = end.agent.world_model if end.agent is not None else None
        out = []
        for eoi, trace in self.traces.items():
            c = self.centres[eoi]
            trace.found = bool(online.found.get(eoi))
            trace.found_t = online.first_correct_t.get(eoi)
            if wm is not None:
                near = [(float(np.linalg.norm(o.position - c)), o) for o in wm.objects.values()]
                near = [(d, o) for d, o in near if d <= MATCH_RADIUS_M]
                if near:
                    d, obj = max(near, key=lambda x: (x[1].n, -x[0]))
                    trace.object_id, trace.object_distance_m = obj.id, round(d, 2)
                    trace.object_observations = obj.n
                    trace.object_colour, trace.object_type = top_label(obj.colors.probs), top_label(obj.types.probs)
                    trace.object_p_match = round(wm.match(obj, eoi)[0], 4)
                    trace.object_peak_p_match = round(max(self.peak.get((eoi, obj.id), 0.0),
                                                          trace.object_p_match), 4)
            r = offline.get(eoi)
            if r is not None:
                trace.report_object_id = r.object_id
                trace.report_distance_m = round(math.dist((r.x, r.y, r.z), c), 2)
                trace.report_t = r.t
            d = parse_description(trace.description)
            stage = loss_stage(trace, self.report_threshold, d.holds)
            out.append({**trace.document(), "stage": stage.name, "stage_detail": stage.detail})
        pairs = match_pairs(wm, end.scenario, self.world) if wm is not None and self.world is not None else []
        document = {"format": EOIS_FORMAT, "report_threshold": self.report_threshold, "eois": out,
                    "calibration": [[round(p, 4), hit] for p, hit in pairs]}
        atomic_write_text(self.path, json.dumps(document, indent=2) + "\n")


def judge(doc: dict[str, Any]) -> dict[str, Stage]:
    """EOI id -> its stage, judged by today's `loss_stage` from the traces an eois.json document stores."""
    names = {f.name for f in dataclasses.fields(EOITrace)}
    out = {}
    for e in doc["eois"]:
        trace = EOITrace(**{k: v for k, v in e.items() if k in names})
        out[e["eoi"]] = loss_stage(trace, float(doc["report_threshold"]), parse_description(trace.description).holds)
    return out


def read_eois(run_dir: Path) -> dict[str, Any] | None:
    """From a run directory's eois.json: `stages` (EOI id -> stage with its detail, `judge`), `in_view` (the share
    of EOIs whose car was ever in view) and `calibration` ((P(match), truth) pairs); None when it has none."""
    try:
        doc = json.loads((run_dir / "eois.json").read_text())
        eois = doc["eois"]
        stages = {eoi: str(stage) for eoi, stage in judge(doc).items()}
        in_view = sum(e["frames_in_view"] > 0 for e in eois) / len(eois) if eois else None
        pairs = [(float(p), bool(hit)) for p, hit in doc.get("calibration", [])]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return {"stages": stages, "in_view": in_view, "calibration": pairs}
