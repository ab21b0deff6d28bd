"""The progress bar on a terminal: simulated time, EOIs reported, objects believed in, wall time."""

from __future__ import annotations

import time
from typing import TextIO

from ..loop import LoopObserver, RunEnd, RunStart, Tick


class ProgressBar(LoopObserver):
    """One line, rewritten every tick (`\\r`), ended by a newline at the end of the run."""

    width = 30

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.wall0 = time.perf_counter()
        self.limit = 1.0
        self.eois = 0

    def on_start(self, start: RunStart) -> None:
        self.limit = float(start.scenario.mission.time_limit_s)
        self.eois = len(start.scenario.mission.eois)

    def on_tick(self, tick: Tick) -> None:
        wm = tick.world_model
        found = len(wm.standing)  # reports made and not withdrawn
        withdrawn = f" ({len(wm.withdrawn)} withdrawn)" if wm.withdrawn else ""
        t = tick.step.t
        done = int(self.width * t / self.limit)
        self.stream.write(f"\r[{'#' * done}{'.' * (self.width - done)}] t {t:5.1f}/{self.limit:g} s  EOIs reported "
                          f"{found}/{self.eois}{withdrawn}  objects {len(wm.objects):3d}  wall "
                          f"{time.perf_counter() - self.wall0:5.1f} s")
        self.stream.flush()

    def on_end(self, end: RunEnd) -> None:
        self.stream.write("\n")
        self.stream.flush()
