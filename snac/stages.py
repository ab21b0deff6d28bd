"""Planners as compositions of stages: Selection (which AOIs, in which order, for how long), Navigation
(how to get there around the KOZs) and Coverage (how to sweep one AOI), in the way Fields2Cover composes
its route and path generators. `StagedPlanner` joins them into waypoints.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from .navigation import NavigationError
from .planner import TRANSIT, Plan
from .state import PlanningState, ReplanTriggers

log = logging.getLogger("snac")

Point2 = tuple[float, float]


@dataclass(frozen=True)
class AOIVisit:
    """One step of a route: sweep AOI `aoi_id`, for at most `budget_s` seconds of flight (None: all of it)."""

    aoi_id: str
    budget_s: float | None = None

    def __post_init__(self) -> None:
        if self.budget_s is not None and not (math.isfinite(self.budget_s) and self.budget_s >= 0):
            raise ValueError(f"AOIVisit {self.aoi_id}: budget_s must be a finite number >= 0 or None, "
                             f"got {self.budget_s!r}")


@runtime_checkable
class Selection(Protocol):
    """High level: the AOIs to visit, in order, each with its time budget."""

    def select(self, state: PlanningState) -> Sequence[AOIVisit]: ...


@runtime_checkable
class Coverage(Protocol):
    """Low level: a sweep path over one AOI, entered near `start`, given what the planning state says is
    already seen ([] when nothing of it can be swept)."""

    def sweep(self, aoi_id: str, start: Point2, state: PlanningState | None = None) -> list[Point2]: ...


@runtime_checkable
class Navigation(Protocol):
    """Mid level: collision-free 2D paths around the (inflated) KOZs; `snac.Navigator` is one."""

    def path(self, start: Sequence[float], goal: Sequence[float]) -> list[Point2]: ...

    def segment_free(self, a: Sequence[float], b: Sequence[float]) -> bool: ...


def truncate(path: Sequence[Point2], length_m: float) -> list[Point2]:
    """The first `length_m` metres of a polyline (its first point at least)."""
    if not path:
        return []
    out = [path[0]]
    left = float(length_m)
    for a, b in zip(path, path[1:]):
        d = math.dist(a, b)
        if d <= left:
            out.append(b)
            left -= d
            continue
        if left > 1e-9:
            f = left / d
            out.append((a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])))
        break
    return out


class StagedPlanner:
    """A planner composed of a Selection, a Coverage and a Navigation: for each selected AOI, navigate to
    its sweep's entry, then fly the sweep (joins that are not free routed around the KOZs), at the
    mission altitude. An AOI whose sweep is empty or unreachable is skipped with a warning. With a
    `horizon` only the first `horizon` visits are flown: the planner is asked again when they are (a
    receding horizon, so each AOI's sweep is planned from what is seen by then). With nothing worth flying
    the plan is empty: the UAV hovers until another trigger than `plan_done` fires."""

    def __init__(self, selection: Selection, coverage: Coverage, navigation: Navigation,
                 triggers: ReplanTriggers = ReplanTriggers(), horizon: int | None = None) -> None:
        if horizon is not None and horizon < 1:
            raise ValueError(f"horizon: expected a number of visits >= 1 or None, got {horizon!r}")
        self.selection = selection
        self.coverage = coverage
        self.navigation = navigation
        self.triggers = triggers
        self.horizon = horizon

    def plan(self, state: PlanningState) -> Plan:
        """Waypoints for the selected AOIs, from the UAV's position."""
        z = state.altitude_m
        here0: Point2 = (float(state.position[0]), float(state.position[1]))
        here = here0
        points: list[Point2] = []
        legs: list[str] = []

        def add(p: Point2, leg: str) -> None:
            if points and math.dist(points[-1], p) < 1e-6:
                return
            if not points and math.dist(here0, p) < 1e-6:
                return
            points.append(p)
            legs.append(leg)

        planned = 0
        for visit in self.selection.select(state):
            if self.horizon is not None and planned >= self.horizon:
                break
            sweep = self.coverage.sweep(visit.aoi_id, here, state)
            if not sweep:
                log.warning("AOI %s has nothing to sweep (it lies within the KOZ margins); it is skipped",
                            visit.aoi_id)
                continue
            try:
                transit = self.navigation.path(here, sweep[0])
                inside = self._sweep(sweep)
            except NavigationError as exc:
                log.warning("AOI %s is skipped: %s", visit.aoi_id, exc)
                continue
            if visit.budget_s is not None:
                inside = truncate([sweep[0], *inside], visit.budget_s * state.speed_mps)[1:]
            planned += 1
            for p in transit[1:-1]:
                add(p, TRANSIT)
            add(sweep[0], visit.aoi_id)
            for p in inside:
                add(p, visit.aoi_id)
            here = sweep[-1] if visit.budget_s is None else (inside[-1] if inside else sweep[0])
        return Plan(waypoints=tuple((x, y, z) for x, y in points), legs=tuple(legs))

    def _sweep(self, sweep: list[Point2]) -> list[Point2]:
        """The sweep after its first point, with joins that are not free routed through the navigation."""
        out: list[Point2] = []
        for a, b in zip(sweep, sweep[1:]):
            if self.navigation.segment_free(a, b):
                out.append(b)
            else:
                out.extend(self.navigation.path(a, b)[1:])
        return out
