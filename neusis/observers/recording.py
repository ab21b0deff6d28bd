"""Recording a mission's frames as a dataset (`sim.dataset`), from any environment: an observer of the loop."""

from __future__ import annotations

from pathlib import Path

from sim import Environment, GroundTruth
from sim.dataset import DatasetWriter, refuse_existing

from ..loop import LoopObserver, RunEnd, RunStart, Tick


class FrameRecorder(LoopObserver):
    """Writes every frame the agent saw (RGB, depth, poses, time; segmentation and truth when the world has
    them) and the step that led to it, as the mission runs; `end.json` says how it ended."""

    def __init__(self, path: Path, env: Environment) -> None:
        self.path = refuse_existing(Path(path))  # before the mission starts, not at its first tick
        self.env = env
        self.writer: DatasetWriter | None = None

    def on_start(self, start: RunStart) -> None:
        env = self.env
        truth = env.truth_objects() if isinstance(env, GroundTruth) else None
        self.writer = DatasetWriter(self.path, start.scenario, env.camera, env.prior_maps(),
                                    type(env).__name__, start.pose, truth)

    def on_tick(self, tick: Tick) -> None:
        assert self.writer is not None
        self.writer.add(tick.frame, tick.step)

    def on_end(self, end: RunEnd) -> None:
        if self.writer is not None:
            self.writer.finish(end.status)
