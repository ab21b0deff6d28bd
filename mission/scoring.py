"""Scoring EOI reports against ground truth: success rate, precision, recall, F1, time to find."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ScenarioError
from .schema import Scenario
from .world import ResolvedWorld, resolve_world

#: A report is correct when within this distance (m, 3D) of its EOI's car (the paper's rule).
MATCH_RADIUS_M = 5.0


@dataclass(frozen=True)
class EOIReport:
    """An agent's claim that EOI `eoi_id` is at (x, y, z), made at simulated time t (s)."""

    eoi_id: str
    x: float
    y: float
    z: float
    t: float


def f1_score(correct: int, reports: int, found: int, eois: int) -> float:
    """F1 of precision (correct / reports) and recall (EOIs found / EOIs), 0 where both are 0; also of
    counts pooled over missions."""
    p = correct / reports if reports else 0.0
    r = found / eois if eois else 0.0
    return 2 * p * r / (p + r) if p + r > 0 else 0.0


@dataclass(frozen=True)
class Score:
    """Metrics of one set of reports (online: all of them; offline: the final one per EOI)."""

    n_eois: int
    n_reports: int
    n_correct_reports: int
    found: dict[str, bool]
    first_correct_t: dict[str, float | None]

    @property
    def success_rate(self) -> float:
        return sum(self.found.values()) / self.n_eois if self.n_eois else 0.0

    @property
    def precision(self) -> float:
        return self.n_correct_reports / self.n_reports if self.n_reports else 0.0

    @property
    def recall(self) -> float:
        return self.success_rate

    @property
    def f1(self) -> float:
        return f1_score(self.n_correct_reports, self.n_reports, sum(self.found.values()), self.n_eois)

    def search_times(self) -> list[float]:
        """Times of the 1st, 2nd, ... EOI found (sorted), as in the paper's search-time columns."""
        return sorted(t for t in self.first_correct_t.values() if t is not None)


def truth_centres(scenario: Scenario, world: ResolvedWorld | None = None) -> dict[str, tuple[float, float, float]]:
    """EOI id -> the centre of its true car (ScenarioError when an EOI has no ground truth)."""
    world = world or resolve_world(scenario)
    eoi_ids = [e.id for e in scenario.mission.eois]
    missing = [e for e in eoi_ids if e not in scenario.truth]
    if missing:
        raise ScenarioError(f"truth.{missing[0]}", "no ground truth for this EOI: cannot score")
    return {e: world.car(scenario.truth[e]).centre for e in eoi_ids}


def is_correct(centres: dict[str, tuple[float, float, float]], eoi_id: str, xyz: tuple[float, float, float],
               radius_m: float = MATCH_RADIUS_M) -> bool:
    """The paper's rule: a report at `xyz` for `eoi_id` is correct when within `radius_m` (3D) of its true car."""
    c = centres.get(eoi_id)
    return c is not None and math.dist(xyz, c) <= radius_m


def score_reports(scenario: Scenario, reports: list[EOIReport], world: ResolvedWorld | None = None,
                  radius_m: float = MATCH_RADIUS_M) -> Score:
    """Score reports: correct when within `radius_m` of the true car of the reported EOI."""
    centres = truth_centres(scenario, world)
    eoi_ids = list(centres)
    found = {e: False for e in eoi_ids}
    first: dict[str, float | None] = {e: None for e in eoi_ids}
    correct = 0
    for r in sorted(reports, key=lambda r: r.t):
        if is_correct(centres, r.eoi_id, (r.x, r.y, r.z), radius_m):  # a report for an unknown EOI is wrong
            correct += 1
            if not found[r.eoi_id]:
                found[r.eoi_id] = True
                first[r.eoi_id] = r.t
    return Score(len(eoi_ids), len(reports), correct, found, first)
