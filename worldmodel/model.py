"""The world model: observations in, a persistent set of objects, EOI reports and a belief map out.

Modes (the rows of the paper's Table III, plus "none" for the no-world-model baseline):
  none       GRiD's observations as they come: no rules, no accumulation;
  reasoning  world-reasoning rules on each observation, no accumulation;
  naive      rules, then association and accumulation by the mean (position, scores);
  bayesian   rules, then a Kalman filter per object, gated association (track ids, then
             Mahalanobis distance) and Bayesian attribute updates through a confusion model.

Reports: an EOI is reported online when its best candidate's P(match) reaches `report_threshold`
(after `min_observations`); in the accumulating modes a standing report whose object's P(match) later
falls below `withdraw_threshold` is withdrawn (kind "withdrawn", kept in `withdrawn`; the report
made stays in `online`, so online metrics count it) and the EOI is searched for again. The mission
may end when every EOI's standing report has stayed at or above `report_threshold` for
`confident_s` (`confident`), not merely when every EOI has a report; with `stop_gain`, only once the
chance that searching on finds a reported EOI elsewhere is below it (the planner searches meanwhile).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator
import shapely
from shapely.geometry import Point

from grid.observations import FrameObservations, Observation
from mission.descriptions import Description, parse_description
from mission.schema import Mission
from mission.vocabulary import CAR_COLORS, CAR_TYPES

from .attributes import AttributeBelief, ConfusionModel, MeanScores, default_colour_model, default_type_model
from .belief import AOIBeliefs, BeliefMap, CoverageMap
from .kalman import GATE_CHI2_3D_99, PositionFilter
from .knowledge import WorldKnowledge
from .reasoning import DEFAULT_RULES, apply_rules
from .reports import Report

Mode = Literal["none", "reasoning", "naive", "bayesian"]


class WorldModelConfig(BaseModel):
    """How observations are judged, accumulated and reported."""

    model_config = ConfigDict(extra="forbid")

    mode: Mode = "bayesian"
    report_threshold: float = Field(0.7, gt=0, le=1, description="P(match) that makes an online report (0.7 beat "
                                    "the replay sweep's 0.9 in the closed loop: benchmarks/results/report-sweep-2026-12-16.md)")
    min_observations: int = Field(2, ge=1, description="observations an object needs before it is reported "
                                                      "(accumulating modes)")
    update_margin: float = Field(0.05, ge=0, description="a new candidate must beat the reported one by this")
    withdraw_threshold: float = Field(0.5, ge=0, le=1, description="a standing report whose object's P(match) falls "
                                      "below this is withdrawn and the EOI searched for again (accumulating modes)")
    confident_s: float = Field(5.0, ge=0, description="the mission may end once every EOI's standing report has "
                               "stayed at or above report_threshold for this long (simulated s; 0: once reported)")
    settle_threshold: float | None = Field(None, gt=0, le=1, description="P(match) a standing report's object must "
                                           "hold for its EOI to count as found: the planner stops searching for it, "
                                           "and the mission may end once every EOI has held it for confident_s; None: "
                                           "report_threshold, and every standing report counts as found")
    stop_gain: float | None = Field(0.03, gt=0, le=1, description="search on after every EOI is reported: the "
                                    "planner also weighs each reported EOI by the chance it is on unseen ground "
                                    "instead (`residual`), and the mission may end only when the sum of those "
                                    "chances is below this, or nothing is left to fly (0.03, from the sweep on "
                                    "training scenarios: benchmarks/results/stop-gain-sweep-2026-12-24/); None "
                                    "(JSON null): a reported EOI is not searched for again, the rule before")
    moved_m: float = Field(2.0, gt=0, description="a reported object that moved this far is reported again")
    gate_chi2: float = Field(GATE_CHI2_3D_99, gt=0, description="Mahalanobis gate (d^2, 3 dof)")
    track_gate_chi2: float | None = Field(None, gt=0, description="gate (d^2, 3 dof) for an observation whose track id "
                                          "already belongs to an object, tried before the nearest object in "
                                          "gate_chi2; None: gate_chi2")
    naive_gate_m: float = Field(3.0, gt=0, description="association radius of the naive mode")
    process_noise: float = Field(0.01, ge=0, description="random-walk noise of a car's position (m^2/s)")
    colour_accuracy: float = Field(0.9, gt=0, lt=1)
    type_accuracy: float = Field(0.9, gt=0, lt=1)
    p_detect: float = Field(0.8, gt=0, le=1, description="belief map: P(a look at the EOI finds it)")
    false_match: float = Field(0.05, gt=0, le=1, description="belief map: P(a false candidate matches)")
    seen_range_m: float = Field(60.0, gt=0, description="coverage map: ground within this range (m) of the camera "
                                                        "counts as seen well (also the planner's footprint)")
    seen_ground_m: float | None = Field(None, gt=0, description="coverage map: and within this ground distance (m), "
                                                                "when set (oracle perception: its report radius)")
    seen_depth_m: float | None = Field(None, gt=0, description="coverage map: and within this planar depth (m), when "
                                                               "set (the depth-measured oracle's radius)")

    @model_validator(mode="after")
    def _withdraw_below_report(self) -> "WorldModelConfig":
        """A withdrawal threshold above the report threshold would take back every report at once."""
        if self.settle_threshold is not None and self.settle_threshold < self.report_threshold:
            raise ValueError(f"settle_threshold ({self.settle_threshold}) must not be below report_threshold "
                             f"({self.report_threshold})")
        if self.withdraw_threshold > self.report_threshold:
            raise ValueError(f"withdraw_threshold ({self.withdraw_threshold}) must not exceed report_threshold "
                             f"({self.report_threshold})")
        return self


@dataclass
class WorldObject:
    """One car the world model believes in, and what supports it."""

    id: int
    position: np.ndarray
    covariance: np.ndarray
    colors: AttributeBelief | MeanScores
    types: AttributeBelief | MeanScores
    filter: PositionFilter | None = None
    points: list[np.ndarray] = field(default_factory=list)
    frames: list[int] = field(default_factory=list)
    track_ids: set[int] = field(default_factory=set)
    first_t: float = 0.0
    last_t: float = 0.0
    rules: list[str] = field(default_factory=list)
    seen: list[dict[str, Any]] = field(default_factory=list)
    """A summary of each observation: frame, time, measured point and its sd, best colour/type, track id."""

    @property
    def n(self) -> int:
        return len(self.frames)

    def sd_m(self) -> float:
        return float(math.sqrt(max(np.linalg.eigvalsh(self.covariance[:2, :2]).max(), 0.0)))


def _phi(x: float) -> float:
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


class WorldModel:
    """Objects, reports and beliefs of one mission (see the module docstring for the modes)."""

    def __init__(self, mission: Mission, knowledge: WorldKnowledge, config: WorldModelConfig | None = None,
                 colour_model: ConfusionModel | None = None, type_model: ConfusionModel | None = None,
                 descriptions: Mapping[str, Description] | None = None) -> None:
        """`descriptions` (EOI id -> parsed description) are parsed from the mission when not given."""
        self.config = c = config or WorldModelConfig()
        self.knowledge = knowledge
        self.descriptions: dict[str, Description] = (
            {e.id: descriptions[e.id] for e in mission.eois} if descriptions is not None
            else {e.id: parse_description(e.description) for e in mission.eois})
        self.colour_model = colour_model or default_colour_model(c.colour_accuracy)
        self.type_model = type_model or default_type_model(c.type_accuracy)
        self.objects: dict[int, WorldObject] = {}
        self._by_track: dict[int, int] = {}
        self._next_id = 1
        self.coverage = CoverageMap(knowledge.half_size_m, max_range_m=c.seen_range_m, max_ground_m=c.seen_ground_m,
                                    max_depth_m=c.seen_depth_m)
        self.belief = BeliefMap(knowledge, self.coverage, c.p_detect, c.false_match)
        self.online: list[Report] = []
        """Every online report made (first reports and updates), withdrawn ones included."""
        self.withdrawn: list[Report] = []
        """One entry per withdrawal: the EOI, the object and its P(match) when the report was taken back."""
        self._reported: dict[str, Report] = {}
        self._confident_since: dict[str, float | None] = {}
        self.trace: list[dict[str, Any]] = []
        self.t = 0.0
        self._matches: dict[tuple[int, str], tuple[float, dict[str, Any]]] = {}  # valid until the object changes

    # ------------------------------------------------------------------------------- updates
    @property
    def accumulating(self) -> bool:
        return self.config.mode in ("naive", "bayesian")

    def update(self, frame_obs: FrameObservations, coverage_cells: np.ndarray | None = None) -> list[Report]:
        """Take one frame's observations (and the ground cells it saw); the online reports it caused, then
        its withdrawals (kind "withdrawn")."""
        self.t = max(self.t, frame_obs.t)
        if coverage_cells is not None:
            self.coverage.mark(coverage_cells)
        if not self.accumulating:  # no accumulation: only this frame's observations count
            self.objects = {}
            self._matches = {}
        used: set[int] = set()
        ids = np.array(list(self.objects), dtype=np.int64)
        positions = np.array([o.position[:2] for o in self.objects.values()]).reshape(-1, 2)
        for obs in sorted(frame_obs.observations, key=lambda o: -o.detection.score):
            point = obs.point
            rules: list[str] = []
            if self.config.mode != "none":
                refined, results = apply_rules(point, self.knowledge, DEFAULT_RULES)
                rules = [f"{r.rule}: {r.action}" for r in results if r.action != "keep"]
                self.trace.append({"frame": obs.frame_index, "box": [round(v, 1) for v in obs.detection.box],
                                   "rules": [(r.rule, r.action, r.reason) for r in results]})
                if refined is None:
                    continue
                point = refined
            target = self._associate(obs, point.xyz, point.cov, used, ids, positions) if self.accumulating else None
            if target is None:
                target = self._new_object(obs, point.xyz, point.cov)
            else:
                self._accumulate(target, obs, point.xyz, point.cov)
            target.rules.extend(rules)
            used.add(target.id)
        withdrawn = self._withdraw()
        return self._report_online() + withdrawn

    def _withdraw(self) -> list[Report]:
        """Take back the standing reports whose object the model no longer believes in (below
        `withdraw_threshold`); the EOI has no standing report until a candidate passes the threshold again."""
        if not self.accumulating:  # objects do not persist: nothing to revise
            return []
        out = []
        for eoi, current in list(self._reported.items()):
            obj = self.objects.get(current.object_id)
            if obj is None:
                continue
            p, terms = self.match(obj, eoi)
            if p < self.config.withdraw_threshold:
                evidence = self._evidence(obj, {**terms, "withdraws": {"t": current.t, "kind": current.kind,
                                                                       "probability": current.probability}})
                r = Report(eoi, obj.id, current.x, current.y, current.z, self.t, p, "withdrawn", evidence)
                del self._reported[eoi]
                self._confident_since.pop(eoi, None)
                self.withdrawn.append(r)
                out.append(r)
        return out

    @property
    def standing(self) -> dict[str, Report]:
        """EOI id -> the report that stands for it now (the latest one made and not withdrawn)."""
        return dict(self._reported)

    @property
    def settled(self) -> dict[str, Report]:
        """EOI id -> its standing report, for the EOIs that count as found (what the planner no longer searches
        for): every standing report, or with `settle_threshold` those whose object holds at least it now."""
        if self.config.settle_threshold is None:
            return dict(self._reported)
        return {e: r for e, r in self._reported.items() if self._current_p(e, r) >= self.config.settle_threshold}

    def _current_p(self, eoi: str, report: Report) -> float:
        """P(match) of a standing report's object now (the report's own when the object is gone or not kept)."""
        obj = self.objects.get(report.object_id) if self.accumulating else None
        return self.match(obj, eoi)[0] if obj is not None else report.probability

    def confident(self, idle: bool = False) -> bool:
        """The mission's stopping rule: every EOI has a standing report whose object stayed at or above the
        report threshold (or `settle_threshold`) for `confident_s`, and, with `stop_gain`, what searching on
        could still find (the sum of `residual`) is below it (`idle`: the planner has nothing left to fly)."""
        steady = all(self._reported.get(e) is not None and (since := self._confident_since.get(e)) is not None
                     and self.t - since >= self.config.confident_s - 1e-9 for e in self.descriptions)
        if not steady or self.config.stop_gain is None or idle:
            return steady
        return sum(v for aois in self._residual().values() for v in aois.values()) < self.config.stop_gain

    def residual(self) -> dict[str, dict[str, float]] | None:
        """Settled EOI -> AOI -> P(it is on that AOI's unseen ground instead of where its report lies)
        (`worldmodel.belief.residual_belief`), for a planner that searches on for it; None without `stop_gain`
        (a reported EOI is not searched for again)."""
        return None if self.config.stop_gain is None else self._residual()

    def _residual(self) -> dict[str, dict[str, float]]:
        return self.belief.residual({e: self._current_p(e, r) for e, r in self.settled.items()})

    def _new_object(self, obs: Observation, z: np.ndarray, R: np.ndarray) -> WorldObject:
        bayes = self.config.mode == "bayesian"
        colors = AttributeBelief(self.colour_model) if bayes else MeanScores(CAR_COLORS)
        types = AttributeBelief(self.type_model) if bayes else MeanScores(CAR_TYPES)
        obj = WorldObject(self._next_id, np.array(z, dtype=np.float64), np.array(R, dtype=np.float64), colors, types,
                          PositionFilter.start(z, R, obs.t, self.config.process_noise) if bayes else None,
                          [np.array(z)], [], set(), obs.t, obs.t)
        self._next_id += 1
        self.objects[obj.id] = obj
        self._observe_attributes(obj, obs, z, R)
        return obj

    def _observe_attributes(self, obj: WorldObject, obs: Observation, z: np.ndarray | None = None,
                            R: np.ndarray | None = None) -> None:
        for eoi in self.descriptions:
            self._matches.pop((obj.id, eoi), None)
        obj.seen.append({"frame": obs.frame_index, "t": obs.t,
                         "xyz": [round(float(v), 2) for v in (obs.point.xyz if z is None else z)],
                         "sd_m": round(float(np.sqrt(np.trace((obs.point.cov if R is None else R)[:2, :2]) / 2)), 2),
                         "color": obs.colors.best()[0] if obs.colors is not None else None,
                         "type": obs.types.best()[0] if obs.types is not None else None,
                         "track_id": obs.track_id, "score": round(obs.detection.score, 3)})
        if obs.colors is not None:
            obj.colors.update(obs.colors.probs)
        if obs.types is not None:
            obj.types.update(obs.types.probs)
        obj.frames.append(obs.frame_index)
        obj.last_t = obs.t
        if obs.track_id is not None:
            obj.track_ids.add(obs.track_id)
            self._by_track[obs.track_id] = obj.id

    def _gate(self, obj: WorldObject, z: np.ndarray, R: np.ndarray, t: float,
              chi2: float | None = None) -> float | None:
        """Distance measure of a measurement from an object, None when outside the gate (`chi2`, bayesian mode;
        default gate_chi2)."""
        if self.config.mode == "bayesian":
            assert obj.filter is not None
            obj.filter.predict(t)
            d2 = obj.filter.mahalanobis2(z, R)
            return d2 if d2 <= (self.config.gate_chi2 if chi2 is None else chi2) else None
        d = float(np.linalg.norm(obj.position[:2] - z[:2]))
        return d if d <= self.config.naive_gate_m else None

    def _associate(self, obs: Observation, z: np.ndarray, R: np.ndarray, used: set[int], ids: np.ndarray,
                   positions: np.ndarray) -> WorldObject | None:
        if obs.track_id is not None and obs.track_id in self._by_track:
            obj = self.objects.get(self._by_track[obs.track_id])
            if obj is not None and obj.id not in used \
                    and self._gate(obj, z, R, obs.t, self.config.track_gate_chi2) is not None:
                return obj
        best, best_d = None, math.inf
        near = ids[np.linalg.norm(positions - z[:2], axis=1) <= 25.0] if len(ids) else ids  # cheap pre-filter
        for oid in near.tolist():
            obj = self.objects[oid]
            if obj.id in used:
                continue
            d = self._gate(obj, z, R, obs.t)
            if d is not None and d < best_d:
                best, best_d = obj, d
        return best

    def _accumulate(self, obj: WorldObject, obs: Observation, z: np.ndarray, R: np.ndarray) -> None:
        if obj.filter is not None:
            obj.filter.update(z, R)
            obj.position, obj.covariance = obj.filter.x.copy(), obj.filter.P.copy()
        else:
            obj.points.append(np.array(z))
            pts = np.array(obj.points)
            obj.position = pts.mean(axis=0)
            obj.covariance = R / len(pts)
        self._observe_attributes(obj, obs, z, R)

    # ------------------------------------------------------------------------------- matching
    def match(self, obj: WorldObject, eoi_id: str) -> tuple[float, dict[str, Any]]:
        """P(object matches EOI) = P(attributes satisfy the formula) x P(inside an AOI the EOI may be in)."""
        key = (obj.id, eoi_id)
        hit = self._matches.get(key)
        if hit is None:
            hit = self._matches[key] = self._match(obj, eoi_id)
        return hit

    def _match(self, obj: WorldObject, eoi_id: str) -> tuple[float, dict[str, Any]]:
        d = self.descriptions[eoi_id]
        p_attr = d.match_probability(obj.colors.probs, obj.types.probs)
        allowed = self.knowledge.aois_for(eoi_id)
        p_in = 1.0
        if allowed:
            sd = max(obj.sd_m(), 0.5)
            pt = Point(float(obj.position[0]), float(obj.position[1]))
            p_in = max(_phi((1 if a.polygon.covers(pt) else -1) * a.polygon.exterior.distance(pt) / sd) for a in allowed)
        return p_attr * p_in, {"p_attributes": p_attr, "p_inside": p_in, "formula": d.formula_text}

    def _evidence(self, obj: WorldObject, terms: dict[str, Any]) -> dict[str, Any]:
        return {**terms, "colors": obj.colors.probs, "types": obj.types.probs, "frames": list(obj.frames),
                "n_observations": obj.n, "track_ids": sorted(obj.track_ids), "position_sd_m": obj.sd_m(),
                "covariance": obj.covariance.round(4).tolist(), "rules": {r: obj.rules.count(r) for r in sorted(set(obj.rules))},
                "observations": obj.seen[-20:], "mode": self.config.mode}

    def _report(self, eoi: str, obj: WorldObject, p: float, terms: dict[str, Any], kind: str) -> Report:
        x, y, z = (float(v) for v in obj.position)
        return Report(eoi, obj.id, x, y, z, self.t, p, kind, self._evidence(obj, terms))

    def _report_online(self) -> list[Report]:
        out = []
        need = self.config.min_observations if self.accumulating else 1
        for eoi in self.descriptions:
            best, best_p, best_terms = None, -1.0, {}
            for obj in self.objects.values():
                if obj.n < need:
                    continue
                p, terms = self.match(obj, eoi)
                if p > best_p:
                    best, best_p, best_terms = obj, p, terms
            if best is None or best_p < self.config.report_threshold:
                continue
            current = self._reported.get(eoi)
            if current is None:
                kind = "online"
            else:
                cur_obj = self.objects.get(current.object_id)
                cur_p = self.match(cur_obj, eoi)[0] if cur_obj is not None else current.probability
                moved = cur_obj is not None and best.id == cur_obj.id and math.dist(
                    (current.x, current.y), (float(best.position[0]), float(best.position[1]))) > self.config.moved_m
                if not (moved or (best.id != current.object_id and best_p > cur_p + self.config.update_margin)):
                    continue
                kind = "update"
            r = self._report(eoi, best, best_p, best_terms, kind)
            self._reported[eoi] = r
            self._confident_since[eoi] = self.t
            self.online.append(r)
            out.append(r)
        self._track_confidence()
        return out

    def _track_confidence(self) -> None:
        """Since when each standing report's object has stayed at or above the report threshold."""
        threshold = self.config.settle_threshold or self.config.report_threshold
        for eoi, current in self._reported.items():
            if self._current_p(eoi, current) < threshold:
                self._confident_since[eoi] = None
            elif self._confident_since.get(eoi) is None:
                self._confident_since[eoi] = self.t

    def offline_reports(self) -> list[Report]:
        """The best candidate for each EOI at the end of the mission (none for an EOI with no candidate)."""
        out = []
        pool: Sequence[WorldObject] = list(self.objects.values())
        if not self.accumulating:  # no accumulation: the best single observation ever reported, or none
            return [Report(r.eoi_id, r.object_id, r.x, r.y, r.z, self.t, r.probability, "offline", r.evidence)
                    for r in self._best_online().values()]
        for eoi in self.descriptions:
            scored = [(self.match(o, eoi), o) for o in pool]
            if not scored:
                continue
            (p, terms), obj = max(scored, key=lambda s: s[0][0])
            if p <= 0:
                continue
            out.append(self._report(eoi, obj, p, terms, "offline"))
        return out

    def _best_online(self) -> dict[str, Report]:
        best: dict[str, Report] = {}
        for r in self.online:
            if r.eoi_id not in best or r.probability > best[r.eoi_id].probability:
                best[r.eoi_id] = r
        return best

    # ----------------------------------------------------------------------------- for the planner
    def best_matches_by_aoi(self) -> dict[str, dict[str, float]]:
        """eoi -> aoi -> the best P(match) among the objects inside that AOI."""
        out: dict[str, dict[str, float]] = {e: {} for e in self.descriptions}
        objects = list(self.objects.values())
        if not objects:
            return out
        xy = np.array([(float(o.position[0]), float(o.position[1])) for o in objects])
        points = shapely.points(xy)
        covered = [shapely.covers(a.polygon, points) for a in self.knowledge.aois]  # one call per AOI
        for i, obj in enumerate(objects):
            for a, inside in zip(self.knowledge.aois, covered):
                if not inside[i]:
                    continue
                for e in self.descriptions:
                    p = self.match(obj, e)[0]
                    out[e][a.id] = max(out[e].get(a.id, 0.0), p)
        return out

    def belief_map(self) -> AOIBeliefs:
        """P(EOI in AOI) per EOI and AOI now, with the AOIs' covered fractions (see worldmodel.belief)."""
        return self.belief.snapshot(self.t, self.best_matches_by_aoi())
