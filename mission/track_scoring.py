"""Scoring track ids against the true cars: id share, ID switches, fragmentation and false merges.

Each frame's observations are matched to true cars by 3D position (`nearest_first`, one observation
per car per frame, within a radius of the car's box centre). Over a stream of frames:
  id share       observations that carry a track id / all observations (and of those matched to a car)
  ID switches    over every true car's observations in frame order, the consecutive pairs that both
                 carry a track id: the share whose ids differ
  fragmentation  distinct track ids per true car, over the cars with at least one id'd observation
  false merges   track ids given to observations of two or more true cars / distinct track ids
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields

import numpy as np

#: An observation counts as one of a car's when within this distance (m, 3D) of its box centre.
TRACK_MATCH_RADIUS_M = 3.0


def nearest_first(points: Sequence[np.ndarray | None], centres: Sequence[np.ndarray],
                  radius_m: float) -> dict[int, int]:
    """Greedy nearest-first matching of points to centres within `radius_m`: point index -> centre index
    (each used at most once; a None point matches nothing)."""
    rows = [i for i, p in enumerate(points) if p is not None]
    if not rows or not len(centres):
        return {}
    pts = np.asarray([points[i] for i in rows], dtype=np.float64).reshape(len(rows), -1)
    d = np.linalg.norm(pts[:, None, :] - np.asarray(centres, dtype=np.float64)[None, :, :], axis=-1)
    r, c = np.nonzero(d <= radius_m)          # only the pairs within the radius, as (distance, point, centre)
    order = np.lexsort((c, r, d[r, c]))       # nearest first; ties by point, then centre index
    out: dict[int, int] = {}
    taken: set[int] = set()
    for k in order.tolist():
        i, j = rows[int(r[k])], int(c[k])
        if i in out or j in taken:
            continue
        out[i] = j
        taken.add(j)
    return out


@dataclass
class TrackCounts:
    """The counts behind the tracking figures of one stream; `add` pools streams."""

    obs: int = 0
    with_id: int = 0
    matched: int = 0
    matched_with_id: int = 0
    pairs: int = 0
    switches: int = 0
    cars_with_id: int = 0
    ids_over_cars: int = 0
    """Sum over the cars of their distinct track ids."""
    ids: int = 0
    """Distinct track ids on matched observations."""
    merged_ids: int = 0
    """Of those, the ids given to two or more true cars."""

    def add(self, other: "TrackCounts") -> None:
        """Pool another stream's counts into these."""
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))

    @property
    def id_share(self) -> float | None:
        return self.with_id / self.obs if self.obs else None

    @property
    def id_share_matched(self) -> float | None:
        return self.matched_with_id / self.matched if self.matched else None

    @property
    def switch_rate(self) -> float | None:
        return self.switches / self.pairs if self.pairs else None

    @property
    def fragmentation(self) -> float | None:
        return self.ids_over_cars / self.cars_with_id if self.cars_with_id else None

    @property
    def false_merge_rate(self) -> float | None:
        return self.merged_ids / self.ids if self.ids else None

    def document(self) -> dict[str, float | int | None]:
        """The counts and the figures, for a JSON file (figures None where their denominator is 0)."""
        figures = {k: (None if (v := getattr(self, k)) is None else round(v, 4))
                   for k in ("id_share", "id_share_matched", "switch_rate", "fragmentation", "false_merge_rate")}
        return {**asdict(self), **figures}


class TrackTally:
    """Follows a stream frame by frame against fixed true cars and counts what its track ids did."""

    def __init__(self, centres: Sequence[Sequence[float]], radius_m: float = TRACK_MATCH_RADIUS_M) -> None:
        if radius_m <= 0:
            raise ValueError(f"radius_m: {radius_m} must be positive")
        self.centres = [np.asarray(c, dtype=np.float64) for c in centres]
        self.radius_m = radius_m
        self._counts = TrackCounts()
        self._seq: dict[int, list[int | None]] = defaultdict(list)  # car index -> its observations' track ids
        self._cars_of: dict[int, set[int]] = defaultdict(set)      # track id -> the cars it was given to

    def add(self, points: Sequence[np.ndarray | None], track_ids: Sequence[int | None]) -> None:
        """One frame's observations: their 3D points and track ids, in the same order."""
        if len(points) != len(track_ids):
            raise ValueError(f"{len(points)} points but {len(track_ids)} track ids")
        c = self._counts
        c.obs += len(points)
        c.with_id += sum(t is not None for t in track_ids)
        for i, car in nearest_first(points, self.centres, self.radius_m).items():
            tid = track_ids[i]
            self._seq[car].append(tid)
            c.matched += 1
            if tid is not None:
                c.matched_with_id += 1
                self._cars_of[tid].add(car)

    def counts(self) -> TrackCounts:
        """The counts so far (a new object; the tally can go on)."""
        c = TrackCounts(**asdict(self._counts))
        for ids in self._seq.values():
            both = [(a, b) for a, b in zip(ids, ids[1:]) if a is not None and b is not None]
            c.pairs += len(both)
            c.switches += sum(a != b for a, b in both)
            known = {t for t in ids if t is not None}
            if known:
                c.cars_with_id += 1
                c.ids_over_cars += len(known)
        c.ids = len(self._cars_of)
        c.merged_ids = sum(len(v) >= 2 for v in self._cars_of.values())
        return c
