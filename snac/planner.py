"""The planner protocol every planner implements, and the plan it returns."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    from .state import PlanningState, ReplanTriggers

TRANSIT = "transit"


@dataclass(frozen=True)
class Plan:
    """ENU waypoints (x, y, z) to fly in order; `legs[i]` labels waypoint i: "transit" or the AOI id swept."""

    waypoints: tuple[tuple[float, float, float], ...]
    legs: tuple[str, ...]

    def __post_init__(self) -> None:
        if len(self.waypoints) != len(self.legs):
            raise ValueError(f"Plan: {len(self.waypoints)} waypoints but {len(self.legs)} leg labels")
        for i, w in enumerate(self.waypoints):
            if len(w) != 3 or not all(math.isfinite(float(v)) for v in w):
                raise ValueError(f"Plan waypoint {i} must be a finite (x, y, z) triple, got {w!r}")

    def aois(self) -> list[str]:
        """The AOI ids swept, in the order they are first entered."""
        return list(dict.fromkeys(leg for leg in self.legs if leg != TRANSIT))


@runtime_checkable
class Planner(Protocol):
    """Plans the flight from a typed planning state; `triggers` say when the loop should ask again."""

    triggers: ReplanTriggers

    def plan(self, state: PlanningState) -> Plan: ...
