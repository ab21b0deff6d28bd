"""An Environment that serves a recorded dataset's frames in order (the paper's offline evaluation).

The flight is the recorded one: commands are accepted and ignored, each `step` moves to the next
recorded frame (its time, pose, KOZ events and collisions), whatever `dt` asks. `replay_scenario`
gives the scenario to fly it with: the recorded one, its time limit cut to the last frame, so the
mission loop ends where the recording does.
"""

from __future__ import annotations

from mission.frame import Frame, Pose
from mission.maps import PriorMaps
from mission.schema import Scenario

from .dataset import Dataset, DatasetError
from .environment import CameraSpec, Command, StepResult, TruthObject


def replay_scenario(dataset: Dataset, scenario: Scenario | None = None) -> Scenario:
    """`scenario` (default: the recorded one) with its time limit cut to the dataset's last frame.

    Another scenario may search other EOIs in the same frames; its world must be the recorded one."""
    scenario = scenario or dataset.scenario
    if scenario.world != dataset.scenario.world:
        raise DatasetError(f"{dataset.path}: the scenario's world is not the recorded one (seed "
                           f"{scenario.world.seed} against {dataset.scenario.world.seed})")
    last = dataset.records[-1].t
    limit = min(scenario.mission.time_limit_s, last)
    return scenario.model_copy(update={"mission": scenario.mission.model_copy(update={"time_limit_s": limit})})


class ReplayEnvironment:
    """The frames of a dataset, one per `step`, in recorded order."""

    def __init__(self, dataset: Dataset) -> None:
        self.dataset = dataset
        self._maps: PriorMaps | None = None
        self._cursor = -1  # the frame `frame()` returns once a step has been made

    @property
    def camera(self) -> CameraSpec:
        return self.dataset.camera

    def reset(self, scenario: Scenario) -> Frame:
        replay_scenario(self.dataset, scenario)  # the world must be the recorded one
        self._cursor = -1
        return self.dataset.frame(0)

    def command(self, command: Command) -> None:
        """Ignored: the flight is the recorded one."""

    def step(self, dt: float) -> StepResult:
        if self._cursor + 1 >= len(self.dataset):
            raise DatasetError(f"{self.dataset.path}: the recording ends after frame {self._cursor} "
                               f"(t = {self.time_s:.1f} s)")
        self._cursor += 1
        return self.dataset.records[self._cursor].step()

    def frame(self) -> Frame:
        return self.dataset.frame(max(self._cursor, 0))

    @property
    def time_s(self) -> float:
        return self.dataset.records[self._cursor].t if self._cursor >= 0 else 0.0

    def pose(self) -> Pose:
        return self.dataset.records[self._cursor].pose if self._cursor >= 0 else self.dataset.start_pose

    def prior_maps(self) -> PriorMaps:
        if self._maps is None:
            self._maps = self.dataset.prior_maps()
        return self._maps

    def close(self) -> None:
        """Nothing to release."""


class ReplayWithTruth(ReplayEnvironment):
    """A replay of a dataset recorded with the world's truth objects and segmentation (for oracle tools)."""

    def truth_objects(self) -> tuple[TruthObject, ...]:
        assert self.dataset.truth is not None
        return self.dataset.truth


def replay_environment(dataset: Dataset) -> ReplayEnvironment:
    """The replay of `dataset`, with ground truth (`sim.GroundTruth`) when it was recorded with the truth
    objects and segmented frames."""
    if dataset.truth is not None and dataset.frame(0).seg is not None:
        return ReplayWithTruth(dataset)
    return ReplayEnvironment(dataset)
