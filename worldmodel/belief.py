"""The belief map P(EOI in AOI) for the planner, and the observed-area map behind its negative evidence.

Model: an EOI is in AOI a with the mission's prior (the rest, 1 - sum of priors, is "elsewhere"),
uniformly inside it. The camera has looked well at a fraction f_a of a (ground seen within
`max_range_m`); a look finds the EOI there with probability p_d. The best candidate inside a matches
the EOI with probability M_a, and a false match has probability eps. Then

    L_a = (1 - p_d f_a) (1 - M_a) + (p_d / eps) M_a,      b_a = prior_a L_a / (sum_a' prior_a' L_a' + rest)

so a covered AOI without a match loses belief, and one with a good match gains it.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Protocol

import numpy as np
from shapely import contains_xy

from mission.camera import backproject
from mission.frame import Frame

from .knowledge import WorldKnowledge


@dataclass
class CoverageMap:
    """Which ground cells (`cell_m` square) the camera has seen within `max_range_m` (3D range) and, when set,
    `max_ground_m` (ground distance from the camera) and `max_depth_m` (planar depth)."""

    half_size_m: float
    cell_m: float = 2.0
    max_range_m: float = 60.0
    stride_px: int = 6
    seen: np.ndarray = field(default=None)  # type: ignore[assignment]
    max_ground_m: float | None = None
    max_depth_m: float | None = None

    def __post_init__(self) -> None:
        n = int(np.ceil(2 * self.half_size_m / self.cell_m))
        if self.seen is None:
            self.seen = np.zeros((n, n), dtype=bool)

    def cells_seen_in(self, frame: Frame) -> np.ndarray:
        """(iy, ix) of the ground cells a frame sees well (pixel grid subsampled), as an N x 2 array."""
        h, w = frame.depth.shape
        v, u = np.mgrid[self.stride_px // 2:h:self.stride_px, self.stride_px // 2:w:self.stride_px]
        u, v = u.ravel(), v.ravel()
        d = frame.depth[v, u].astype(np.float64)
        ok = np.isfinite(d) & (d > 0)
        if self.max_depth_m is not None:
            ok &= d <= self.max_depth_m
        pts = backproject(frame.camera, frame.intrinsics, u[ok], v[ok], d[ok])
        rel = pts - frame.camera.position
        keep = (np.linalg.norm(rel, axis=1) <= self.max_range_m) & (pts[:, 2] < 2.5)
        if self.max_ground_m is not None:
            keep &= np.hypot(rel[:, 0], rel[:, 1]) <= self.max_ground_m
        iy, ix, inside = self._index(pts[keep])
        n = self.seen.shape[1]
        flat = np.unique(iy[inside] * n + ix[inside])  # the order of np.unique(..., axis=0) on (iy, ix), faster
        return np.stack([flat // n, flat % n], axis=1)

    def _index(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cell (iy, ix) holding each ENU point (only x, y are read), and whether it lies on the map."""
        ix = np.floor((points[:, 0] + self.half_size_m) / self.cell_m).astype(np.int64)
        iy = np.floor((points[:, 1] + self.half_size_m) / self.cell_m).astype(np.int64)
        n = self.seen.shape[0]
        return iy, ix, (ix >= 0) & (ix < n) & (iy >= 0) & (iy < n)

    def mark(self, cells: np.ndarray) -> None:
        if len(cells):
            self.seen[cells[:, 0], cells[:, 1]] = True

    def update(self, frame: Frame) -> np.ndarray:
        """Mark what the frame sees; returns the cells (for recording)."""
        cells = self.cells_seen_in(frame)
        self.mark(cells)
        return cells

    def snapshot(self) -> "CoverageMap":
        """A read-only copy of the map (what the planner reads)."""
        seen = self.seen.copy()
        seen.setflags(write=False)
        return CoverageMap(self.half_size_m, self.cell_m, self.max_range_m, self.stride_px, seen, self.max_ground_m,
                           self.max_depth_m)

    def seen_at(self, points: np.ndarray) -> np.ndarray:
        """Whether the cells holding the ground points (N x 2, ENU) are seen (False outside the map)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        iy, ix, inside = self._index(pts)
        out = np.zeros(len(pts), dtype=bool)
        out[inside] = self.seen[iy[inside], ix[inside]]
        return out

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        n = self.seen.shape[0]
        c = -self.half_size_m + (np.arange(n) + 0.5) * self.cell_m
        return np.meshgrid(c, c)  # x, y of every cell


@dataclass
class BeliefMap:
    """P(EOI in AOI) per EOI and AOI, from priors, coverage and candidates (see the module docstring)."""

    world: WorldKnowledge
    coverage: CoverageMap
    p_detect: float = 0.8
    false_match: float = 0.05
    _masks: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        xs, ys = self.coverage.centres()
        for a in self.world.aois:
            self._masks[a.id] = contains_xy(a.polygon, xs, ys)

    def covered_fraction(self) -> dict[str, float]:
        """f_a: the part of each AOI's cells seen well."""
        out = {}
        for a in self.world.aois:
            m = self._masks[a.id]
            out[a.id] = float(self.coverage.seen[m].mean()) if m.any() else 0.0
        return out

    def snapshot(self, t: float, best_match: Mapping[str, Mapping[str, float]]) -> "AOIBeliefs":
        """The belief map at time t as a typed, immutable value (what the planner reads)."""
        f = self.covered_fraction()
        return AOIBeliefs(t, aoi_posterior(self.world.aois, f, best_match, self.p_detect, self.false_match), f)

    def residual(self, reported: Mapping[str, float]) -> dict[str, dict[str, float]]:
        """`residual_belief` for the reported EOIs on this map's priors and coverage."""
        return residual_belief(self.world.aois, self.covered_fraction(), reported, self.p_detect)

    def beliefs(self, best_match: Mapping[str, Mapping[str, float]]) -> dict[str, dict[str, float]]:
        """eoi -> aoi -> P(EOI in AOI); `best_match[eoi][aoi]` is M_a (missing: 0)."""
        return aoi_posterior(self.world.aois, self.covered_fraction(), best_match, self.p_detect, self.false_match)


class _AOIPriors(Protocol):
    id: str
    priors: Mapping[str, float]


def _priors(aois: Sequence[_AOIPriors], eoi: str) -> tuple[dict[str, float], float]:
    """An EOI's prior per AOI, and the rest (1 - their sum, at least 0): its prior of being elsewhere."""
    prior = {a.id: a.priors.get(eoi, 0.0) for a in aois}
    return prior, max(0.0, 1.0 - sum(prior.values()))


def aoi_posterior(aois: Sequence[_AOIPriors], covered: Mapping[str, float],
                  best_match: Mapping[str, Mapping[str, float]], p_detect: float = 0.8,
                  false_match: float = 0.05) -> dict[str, dict[str, float]]:
    """eoi -> aoi -> P(EOI in AOI) from the AOIs' priors, their covered fractions f_a and the best matches M_a
    (the equations of the module docstring; with nothing covered and no match, the priors)."""
    eois = sorted({e for a in aois for e in a.priors})
    out: dict[str, dict[str, float]] = {}
    for e in eois:
        prior, rest = _priors(aois, e)
        weights = {}
        for a in aois:
            m = float(best_match.get(e, {}).get(a.id, 0.0))
            lik = (1 - p_detect * covered[a.id]) * (1 - m) + (p_detect / false_match) * m
            weights[a.id] = prior[a.id] * lik
        z = sum(weights.values()) + rest
        out[e] = {a: (w / z if z > 0 else 0.0) for a, w in weights.items()}
    return out


def residual_belief(aois: Sequence[_AOIPriors], covered: Mapping[str, float], reported: Mapping[str, float],
                    p_detect: float = 0.8) -> dict[str, dict[str, float]]:
    """eoi -> aoi -> P(a reported EOI is on the unseen ground of that AOI instead of where it was reported), for
    `reported`: EOI e -> P_e, its report's P(match) now:

        R_e,a = (1 - P_e) prior_a (1 - f_a) / (sum_a' prior_a' (1 - p_d f_a') + rest_e)

    the chance the report is wrong times where the EOI is then, given that the looks so far found nothing
    else (the reported AOI included: the EOI may be another car in it)."""
    out: dict[str, dict[str, float]] = {}
    for e, p in reported.items():
        prior, rest = _priors(aois, e)
        z = sum(prior[a] * (1 - p_detect * covered[a]) for a in prior) + rest
        wrong = min(1.0, max(0.0, 1.0 - p))
        out[e] = {a: (wrong * prior[a] * (1 - covered[a]) / z if z > 0 else 0.0) for a in prior}
    return out


@dataclass(frozen=True)
class AOIBeliefs:
    """P(EOI in AOI) for every EOI and AOI at simulated time `t`, and the fraction of each AOI seen well."""

    t: float
    p: Mapping[str, Mapping[str, float]]
    covered: Mapping[str, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "p", MappingProxyType({e: MappingProxyType(dict(a)) for e, a in self.p.items()}))
        object.__setattr__(self, "covered", MappingProxyType(dict(self.covered)))

    def of(self, eoi_id: str, aoi_id: str) -> float:
        """P(the EOI is in the AOI) (0 for a pair the map does not hold)."""
        return float(self.p.get(eoi_id, {}).get(aoi_id, 0.0))

    def mass(self, aoi_id: str, without: Collection[str] = ()) -> float:
        """The expected number of EOIs in an AOI: the sum of its beliefs over the EOIs (those in `without` left out)."""
        return float(sum(a.get(aoi_id, 0.0) for e, a in self.p.items() if e not in without))

    def max_change(self, other: "AOIBeliefs | None") -> float:
        """The largest absolute difference of one belief between two maps (inf when there is no other)."""
        if other is None:
            return float("inf")
        keys = {(e, a) for e, aois in self.p.items() for a in aois} | {(e, a) for e, aois in other.p.items() for a in aois}
        return max((abs(self.of(e, a) - other.of(e, a)) for e, a in keys), default=0.0)
