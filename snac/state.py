"""What a planner sees when it plans (`PlanningState`), and the named triggers on which the loop asks it to."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from mission.schema import Mission
from worldmodel.belief import AOIBeliefs, CoverageMap, aoi_posterior
from worldmodel.reports import Report

from .navigation import Navigator

#: The trigger names the mission loop logs with each plan.
START = "start"
PLAN_DONE = "plan_done"
EOI_REPORTED = "eoi_reported"
BELIEF_CHANGED = "belief_changed"
TRIGGERS = (START, PLAN_DONE, EOI_REPORTED, BELIEF_CHANGED)


@dataclass(frozen=True)
class ReplanTriggers:
    """When a planner wants a new plan: when the current one is flown, after a new report, or when a
    belief in the map moved by more than `belief_change` since the last plan (None: never)."""

    plan_done: bool = True
    eoi_reported: bool = False
    belief_change: float | None = None

    def __post_init__(self) -> None:
        if self.belief_change is not None and not (math.isfinite(self.belief_change) and 0 < self.belief_change <= 1):
            raise ValueError(f"belief_change: expected a number in (0, 1] or None, got {self.belief_change!r}")


@dataclass(frozen=True)
class PlanningState:
    """Everything a planner may use, never the simulator: where the UAV is, the time it has left,
    the world model's beliefs and coverage, the reports so far, the mission (AOIs, KOZs) and a navigator."""

    t: float
    time_left_s: float
    position: tuple[float, float]
    speed_mps: float
    mission: Mission
    beliefs: AOIBeliefs
    coverage: CoverageMap
    reports: tuple[Report, ...]
    navigator: Navigator
    trigger: str = START
    residual: Mapping[str, Mapping[str, float]] | None = None
    """Reported EOI -> AOI -> the chance it is on that AOI's unseen ground instead (`WorldModel.residual`, with
    the world model's `stop_gain`): the planner searches for it too; None: a reported EOI is not searched for."""

    @property
    def altitude_m(self) -> float:
        return float(self.mission.altitude_m)

    @property
    def reported_eois(self) -> frozenset[str]:
        """The EOIs that already have an online report."""
        return frozenset(r.eoi_id for r in self.reports)


def prior_state(mission: Mission, navigator: Navigator, position: tuple[float, float], speed_mps: float = 10.0,
                half_size_m: float = 250.0, t: float = 0.0) -> PlanningState:
    """A planning state before any evidence: beliefs are the mission's priors, nothing covered, no reports."""
    covered = {a.id: 0.0 for a in mission.aois}
    beliefs = AOIBeliefs(t, aoi_posterior(mission.aois, covered, {}), covered)
    return PlanningState(t, float(mission.time_limit_s) - t, (float(position[0]), float(position[1])), speed_mps,
                         mission, beliefs, CoverageMap(half_size_m).snapshot(), (), navigator)
