"""The run's pictures: `trajectory.png` (bird's-eye view with the path and the reports) and `frames.png`
(annotated camera frames: one every twelfth of the mission, plus every frame with a new report)."""

from __future__ import annotations

import importlib
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from grid import FrameObservations
from mission.frame import Frame
from mission.io import atomic_write_bytes
from worldmodel import Report

from ..loop import LoopObserver, RunEnd, RunStart, Tick
from .metrics import MetricsObserver


@dataclass
class _Sheet:
    """Annotated thumbnails for the contact sheet: one every `every_s`, plus every frame with a new report."""

    every_s: float
    report_threshold: float
    tiles: list[tuple[float, np.ndarray, str]] = field(default_factory=list)
    next_t: float = 0.0
    max_tiles: int = 16

    def offer(self, frame: Frame, fo: FrameObservations, reports: tuple[Report, ...]) -> None:
        if frame.t + 1e-9 < self.next_t and not reports:
            return
        if len(self.tiles) >= self.max_tiles and not reports:
            return
        self.next_t = frame.t + self.every_s
        img = np.ascontiguousarray(frame.rgb.copy())
        for o in fo.observations:
            best = max(o.matches.values(), default=0.0)
            colour = (255, 60, 60) if best >= self.report_threshold else (60, 220, 60)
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


class ContactSheet(LoopObserver):
    """`frames.png`: detections boxed (red when they match an EOI above the report threshold), report frames kept."""

    def __init__(self, path: Path, report_threshold: float) -> None:
        self.path = path
        self.report_threshold = report_threshold
        self.sheet: _Sheet | None = None

    def on_start(self, start: RunStart) -> None:
        self.sheet = _Sheet(every_s=max(start.scenario.mission.time_limit_s / 12, 1.0),
                            report_threshold=self.report_threshold)

    def on_tick(self, tick: Tick) -> None:
        if self.sheet is not None:
            self.sheet.offer(tick.frame, tick.observations, tick.reports)

    def on_end(self, end: RunEnd) -> None:
        if self.sheet is not None:
            self.sheet.write(self.path)


class TrajectoryPicture(LoopObserver):
    """`trajectory.png`: the scenario from above with the flight path, online (dots) and offline (stars) reports."""

    def __init__(self, path: Path, config_name: str, metrics: MetricsObserver) -> None:
        self.path = path
        self.config_name = config_name
        self.metrics = metrics

    def on_start(self, start: RunStart) -> None:
        importlib.import_module("neusis.bev_plot")  # matplotlib loaded now, not in the (perhaps interrupted) end

    def on_end(self, end: RunEnd) -> None:
        try:
            self._draw(end)
        except Exception as exc:  # noqa: BLE001 - pictures must never cost the run its other files
            print(f"neusis: warning: could not draw the trajectory: {exc}", file=sys.stderr)

    def _draw(self, end: RunEnd) -> None:
        from ..bev_plot import draw_scenario

        path_xy = self.metrics.path_xy
        metrics = self.metrics.metrics or {}

        def overlay(ax: Any, colors: dict[str, Any]) -> None:
            if len(path_xy) > 1:
                xs, ys = zip(*path_xy)
                ax.plot(xs, ys, color="#1f3fbf", lw=1.3, alpha=0.85, zorder=40, label="flight path")
            for r in end.online:
                ax.plot(r.x, r.y, marker="o", ms=8, mfc=colors.get(r.eoi_id, "red"), mec="black", mew=0.8,
                        zorder=45, ls="none")
                ax.annotate(f"{r.eoi_id}@{r.t:.0f}s", (r.x, r.y), xytext=(5, 5), textcoords="offset points",
                            fontsize=6.5, zorder=46)
            for r in end.offline:
                ax.plot(r.x, r.y, marker="*", ms=13, mfc=colors.get(r.eoi_id, "red"), mec="black", mew=0.8,
                        zorder=47, ls="none")

        scored = (f"success {metrics['success_rate']:.2f}, online F1 {metrics['online']['f1']:.2f}, "
                  if metrics.get("scored") else "")
        violations = metrics.get("koz_violations", len(self.metrics.koz_entries))
        draw_scenario(end.scenario, self.path, show_truth=bool(metrics.get("scored")), overlay=overlay,
                      world=self.metrics.world,
                      title_extra=f"\nrun '{self.config_name}': {scored}{violations} KOZ violations; "
                                  f"path blue, reports \u25cf online / \u2605 offline, true cars ringed")
