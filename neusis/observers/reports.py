"""`report.json`: the online reports, rewritten (atomically) at every report, and the offline ones at the end."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from mission import atomic_write_text
from worldmodel import Report
from worldmodel.reports import reports_document

from ..loop import LoopObserver, RunEnd, RunStart, Tick
from .events import json_default


class ReportWriter(LoopObserver):
    """Keeps `report.json` current: a crash after a report never loses it."""

    def __init__(self, path: Path, config_name: str) -> None:
        self.path = path
        self.config_name = config_name
        self.seed: int | None = None

    def write(self, online: Sequence[Report], offline: Sequence[Report], withdrawn: Sequence[Report] = ()) -> None:
        doc = reports_document(online, offline, {"scenario_seed": self.seed, "config": self.config_name}, withdrawn)
        atomic_write_text(self.path, json.dumps(doc, indent=1, default=json_default) + "\n")

    def on_start(self, start: RunStart) -> None:
        self.seed = start.scenario.world.seed

    def on_tick(self, tick: Tick) -> None:
        if tick.reports:
            self.write(tick.world_model.online, [], tick.world_model.withdrawn)

    def on_end(self, end: RunEnd) -> None:
        self.seed = end.scenario.world.seed
        self.write(end.online, end.offline, end.withdrawn)
