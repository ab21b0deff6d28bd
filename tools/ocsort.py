"""OC-SORT multi-object tracking in numpy, and a `NoTracker` for the "tracking off" ablation.

Implements Observation-Centric SORT from
    J. Cao, J. Pang, X. Weng, R. Khirodkar, K. Kitani, "Observation-Centric SORT: Rethinking SORT
    for Robust Multi-Object Tracking", CVPR 2023 (arXiv:2203.14360); reference code
    https://github.com/noahcao/OC_SORT (MIT). Written here from the paper and that code because
    boxmot is AGPL, the `ocsort` package is unbuildable and Roboflow `trackers` needs opencv-python
    (DESIGN.md section 5). No dependency beyond numpy and pydantic: the assignment problem is solved
    by our own O(n^3) Hungarian method (`linear_assignment`).

Per frame (`OCSort.update`):
1. every track's Kalman filter (SORT's state [x, y, s, r, dx, dy, ds]: box centre, area, aspect
   ratio, constant velocity) predicts this frame's box;
2. first association: Hungarian on IoU(detection, prediction) + inertia * OCM, where OCM
   (Observation-Centric Momentum) rewards a detection whose direction from the track's observation
   `delta_t` frames ago agrees with the track's observed direction of motion; pairs with IoU below
   `iou_threshold` are rejected;
3. OCR (Observation-Centric Recovery): the detections and tracks left over are associated again by
   IoU against each track's *last observation* (not its prediction), which recovers targets that
   stopped or slowed while unseen;
4. a matched track that had been lost gets ORU (Observation-Centric Re-Update): its filter is
   rolled back to its last observation and re-run along a virtual trajectory interpolated linearly
   between that observation and the new one, so that the velocity learned while coasting is replaced;
5. unmatched detections start tentative tracks; tracks unseen for more than `max_age` frames die.

Camera-motion compensation (`OCSort.warp`, called before `update`): a caller that knows how the
camera moved since the last frame passes a function mapping boxes of the last image into the new
one, and every live track (filter state, the state saved for ORU, last observation, the observations
OCM uses) is moved by it, so that association compares boxes in the same image coordinates. The
tracker itself knows nothing of cameras; the `track` tool's OC-SORT backend builds the function from
the frames' poses and depth (`tools.backends.tracking.map_boxes`) when `ego_motion` is on.

Which tracks `update` returns: the *confirmed* tracks that a detection was matched to in this
frame (`Track.detection` is that detection, `Track.box` its box, `time_since_update == 0`), sorted
by id. With `return_coasting=True` it also returns the confirmed tracks that are alive but unmatched
this frame (`detection=None`, the box is the filter's prediction, `time_since_update >= 1`).
A track is confirmed when it has been matched in `min_hits` consecutive frames after the frame it
was born in (SORT's rule, so with min_hits=3 a new target appears on its 4th consecutive frame);
during the first `min_hits` frames of a sequence every matched track is output at once, as in the
reference. Ids are given when a track is first output, so they are 1, 2, 3, ... with no gaps left by
tentative tracks that never got confirmed, and they never change.

Deliberate differences from the reference code (all small, all documented on the config):
- `sticky_confirmation` (default True): once confirmed, a track stays confirmed, so it is output as
  soon as it is re-found after an occlusion (the reference waits for min_hits new hits again);
  False restores the reference rule.
- The birth detection is stored as the track's first observation (the reference starts with an
  empty observation history), so OCM and ORU can use it.
- ORU applies the re-found observation once (the reference's virtual trajectory ends at the new
  observation and then updates with it a second time).
- Ids are per tracker instance (the reference uses a global counter) and `reset()` restarts them.
- `match_labels` (default False, the reference is class-agnostic) forbids matching a detection to a
  track born from a detection with another label.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import Protocol

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from .types import Box, Detection, Track

__all__ = ["NoTracker", "OCSort", "OCSortConfig", "Tracker", "iou_matrix", "linear_assignment"]


# ----------------------------------------------------------------------------- assignment


def linear_assignment(cost: np.ndarray) -> np.ndarray:
    """Minimum-cost assignment of a rectangular cost matrix: (k, 2) int array of (row, col), k = min(n, m).

    Hungarian method with potentials and shortest augmenting paths (Kuhn-Munkres in the
    Jonker-Volgenant form), O(n^2 m) for n <= m; rows sorted ascending. Ties are broken towards the
    lowest column index, so the result is deterministic.
    """
    c = np.asarray(cost, dtype=np.float64)
    if c.ndim != 2:
        raise ValueError(f"cost matrix must be 2-D, got shape {c.shape}")
    if c.size == 0:
        return np.empty((0, 2), dtype=np.int64)
    if not np.all(np.isfinite(c)):
        raise ValueError("cost matrix must be finite")
    transposed = c.shape[0] > c.shape[1]
    if transposed:
        c = c.T
    n, m = c.shape
    # 1-based as in the classic formulation: column 0 is a virtual column holding the row being added.
    u = np.zeros(n + 1)
    v = np.zeros(m + 1)
    p = np.zeros(m + 1, dtype=np.int64)    # p[j]: row assigned to column j (0: none)
    way = np.zeros(m + 1, dtype=np.int64)  # way[j]: previous column on the augmenting path
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = np.full(m + 1, np.inf)
        used = np.zeros(m + 1, dtype=bool)
        while True:
            used[j0] = True
            i0 = p[j0]
            cols = np.flatnonzero(~used[1:]) + 1
            reduced = c[i0 - 1, cols - 1] - u[i0] - v[cols]
            better = reduced < minv[cols]
            minv[cols[better]] = reduced[better]
            way[cols[better]] = j0
            k = int(np.argmin(minv[cols]))
            delta = minv[cols[k]]
            j1 = int(cols[k])
            u[p[used]] += delta
            v[used] -= delta
            minv[~used] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while j0:  # augment along the path
            j1 = int(way[j0])
            p[j0] = p[j1]
            j0 = j1
    cols = np.flatnonzero(p[1:])
    pairs = np.stack([p[cols + 1] - 1, cols], axis=1).astype(np.int64)
    if transposed:
        pairs = pairs[:, ::-1]
    return pairs[np.argsort(pairs[:, 0], kind="stable")]


# ----------------------------------------------------------------------------- geometry


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of (N, 4) and (M, 4) arrays of (x0, y0, x1, y1) boxes: an (N, M) array."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    ix = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    iy = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = ix * iy
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def _box_to_z(box: np.ndarray) -> np.ndarray:
    """(x0, y0, x1, y1) -> measurement (cx, cy, area, aspect w/h)."""
    x0, y0, x1, y1 = box.tolist()  # Python floats: numpy's per-element overhead dominates four numbers
    w, h = x1 - x0, y1 - y0
    return np.array([x0 + w / 2, y0 + h / 2, w * h, w / h])


def _z_to_box(z: np.ndarray) -> np.ndarray | None:
    """(cx, cy, area, aspect, ...) -> (x0, y0, x1, y1), or None when the state is not a valid box."""
    cx, cy, s, r = z[:4].tolist()
    if not (math.isfinite(cx) and math.isfinite(cy) and math.isfinite(s) and math.isfinite(r) and s > 0 and r > 0):
        return None
    w = math.sqrt(s * r)
    h = s / w
    return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])


def _centres(boxes: np.ndarray) -> np.ndarray:
    """Centres (…, 2) of (…, 4) boxes."""
    return np.stack([(boxes[..., 0] + boxes[..., 2]) / 2, (boxes[..., 1] + boxes[..., 3]) / 2], axis=-1)


def _direction(from_box: np.ndarray, to_box: np.ndarray) -> np.ndarray:
    """Unit vector (dx, dy) from one box centre to another (zero when the centres coincide); boxes broadcast."""
    if from_box.ndim == 1 and to_box.ndim == 1:  # one pair: the same arithmetic on Python floats
        a0, a1, a2, a3 = from_box.tolist()
        b0, b1, b2, b3 = to_box.tolist()
        dx, dy = (b0 + b2) / 2 - (a0 + a2) / 2, (b1 + b3) / 2 - (a1 + a3) / 2
        n = math.sqrt(dx * dx + dy * dy) + 1e-6
        return np.array([dx / n, dy / n])
    d = _centres(to_box) - _centres(from_box)
    return d / (np.linalg.norm(d, axis=-1, keepdims=True) + 1e-6)


def _warp_state(x: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Filter state `x` moved onto `box`: centre, area and aspect from the box; velocities scaled with it."""
    z = _box_to_z(box)
    k = math.sqrt(float(z[2]) / float(x[2]))  # x[2] > 0: the caller checked that x is a box
    out = x.copy()
    out[:4] = z
    out[4:6] *= k          # the object's own image motion scales with its size (1 / depth)
    out[6] *= k * k
    return out


# ----------------------------------------------------------------------------- Kalman filter

_F = np.eye(7)
_F[0, 4] = _F[1, 5] = _F[2, 6] = 1.0
_H = np.eye(4, 7)
# SORT's / OC-SORT's noise settings (pixels, pixels^2 for the area).
_Q = np.diag([1.0, 1.0, 1.0, 1.0, 0.01, 0.01, 0.0001])
_R = np.diag([1.0, 1.0, 10.0, 10.0])
_P0 = np.diag([10.0, 10.0, 10.0, 10.0, 1e4, 1e4, 1e4])


class _BoxKalman:
    """Constant-velocity Kalman filter on [cx, cy, s, r, dcx, dcy, ds] (SORT's box model)."""

    def __init__(self, z: np.ndarray) -> None:
        self.x = np.zeros(7)
        self.x[:4] = z
        self.P = _P0.copy()

    def predict(self) -> None:
        """One frame ahead; a shrinking area is not allowed to go below zero (as SORT)."""
        if self.x[6] + self.x[2] <= 0:
            self.x[6] = 0.0
        self.x = _F @ self.x
        self.P = _F @ self.P @ _F.T + _Q

    def update(self, z: np.ndarray) -> None:
        """Correct with a measurement (cx, cy, s, r); Joseph-form covariance update."""
        y = z - _H @ self.x
        S = _H @ self.P @ _H.T + _R
        K = np.linalg.solve(S, _H @ self.P).T  # P H^T S^-1 (S and P symmetric)
        self.x = self.x + K @ y
        ikh = np.eye(7) - K @ _H
        self.P = ikh @ self.P @ ikh.T + K @ _R @ K.T

    def box(self) -> np.ndarray | None:
        """The state's box, or None when the state is not a valid box."""
        return _z_to_box(self.x)

    def copy(self) -> _BoxKalman:
        """An independent copy of the filter."""
        new = _BoxKalman.__new__(_BoxKalman)
        new.x, new.P = self.x.copy(), self.P.copy()
        return new


# ----------------------------------------------------------------------------- tracks


class _Tracklet:
    """One track's state: its filter, recent observations and counters."""

    def __init__(self, detection: Detection, frame: int, delta_t: int) -> None:
        box = np.array(detection.box)
        self.kf = _BoxKalman(_box_to_z(box))
        self.delta_t = delta_t
        self.label = detection.label
        self.birth_frame = frame
        self.last_frame = frame                    # frame of the last observation
        self.last_obs = box
        self.observations: dict[int, np.ndarray] = {frame: box}
        self.velocity: np.ndarray | None = None   # observed unit direction of motion (dx, dy)
        self.saved = (self.kf.x.copy(), self.kf.P.copy())  # filter right after the last observation
        self.hits = 1                              # detections assigned, birth included
        self.hit_streak = 0                        # consecutive matched frames after birth (SORT)
        self.time_since_update = 0
        self.detection: Detection | None = detection
        self.prediction: np.ndarray | None = box
        self.id: int | None = None                 # given when first output

    def copy(self) -> _Tracklet:
        """An independent copy: the filter and the observations' dict are copied; the boxes, directions and
        detections are shared, as nothing changes them in place (each update makes new ones)."""
        new = copy.copy(self)
        new.kf = self.kf.copy()
        new.observations = dict(self.observations)
        return new

    def predict(self) -> np.ndarray | None:
        """Advance the filter to the current frame; the predicted box (None: invalid state)."""
        self.kf.predict()
        if self.time_since_update > 0:
            self.hit_streak = 0
        self.time_since_update += 1
        self.detection = None
        self.prediction = self.kf.box()
        return self.prediction

    def previous_obs(self, frame: int) -> np.ndarray:
        """The observation `delta_t` frames before `frame` (or the nearest later one, else the last)."""
        for dt in range(self.delta_t, 0, -1):
            obs = self.observations.get(frame - dt)
            if obs is not None:
                return obs
        return self.last_obs

    def update(self, detection: Detection, frame: int, use_oru: bool) -> None:
        """Assign this frame's detection: OCM velocity, ORU re-update after a gap, filter update."""
        box = np.array(detection.box)
        z = _box_to_z(box)
        self.velocity = _direction(self.previous_obs(frame), box)
        gap = frame - self.last_frame
        if use_oru and gap > 1:
            self._re_update(box, gap)
        self.kf.update(z)
        self.saved = (self.kf.x.copy(), self.kf.P.copy())
        self.last_obs = box
        self.last_frame = frame
        self.observations[frame] = box
        for k in [k for k in self.observations if k < frame - self.delta_t]:
            del self.observations[k]
        self.hits += 1
        self.hit_streak += 1
        self.time_since_update = 0
        self.detection = detection

    def _re_update(self, box: np.ndarray, gap: int) -> None:
        """ORU: roll back to the last observation and filter along a virtual linear trajectory.

        Interpolates centre, width and height linearly (as the reference) over the `gap` frames;
        ends with the filter predicted to the current frame, ready for the real observation.
        """
        self.kf.x, self.kf.P = self.saved[0].copy(), self.saved[1].copy()
        a, b = self.last_obs, box
        ca, cb = _centres(a), _centres(b)
        wa, ha = a[2] - a[0], a[3] - a[1]
        wb, hb = b[2] - b[0], b[3] - b[1]
        for i in range(1, gap):
            f = i / gap
            c = ca + f * (cb - ca)
            w, h = wa + f * (wb - wa), ha + f * (hb - ha)
            self.kf.predict()
            self.kf.update(np.array([c[0], c[1], w * h, w / h]))
        self.kf.predict()


# ----------------------------------------------------------------------------- trackers


class Tracker(Protocol):
    """What the `track` tool's backends need: per-frame update and a reset between missions."""

    def update(self, detections: list[Detection]) -> list[Track]:
        """Tracks for this frame's detections."""
        ...

    def reset(self) -> None:
        """Forget every track; ids start again at 1."""
        ...


class OCSortConfig(BaseModel):
    """Settings of the OC-SORT tracker (defaults: the paper's / reference code's)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    det_thresh: float = Field(0.3, ge=0, le=1, description="detections scoring below this are ignored")
    max_age: int = Field(30, ge=0, description="a track unmatched for more than this many frames dies")
    min_hits: int = Field(3, ge=0, description="consecutive matches after birth before a track is output")
    iou_threshold: float = Field(0.3, gt=0, le=1, description="least IoU for a detection-track match")
    delta_t: int = Field(3, ge=1, description="frames between the observations that give a track's direction")
    inertia: float = Field(0.2, ge=0, description="weight of the OCM direction-consistency term (0: off)")
    use_ocr: bool = Field(True, description="second association against last observations (OCR)")
    use_oru: bool = Field(True, description="re-update the filter along a virtual trajectory after a gap (ORU)")
    return_coasting: bool = Field(False, description="also return confirmed tracks unmatched this frame")
    sticky_confirmation: bool = Field(True, description="a confirmed track stays confirmed through gaps "
                                      "(False: needs min_hits new hits after each gap, as the reference)")
    match_labels: bool = Field(False, description="only match detections to tracks of the same label")
    ego_motion: bool = Field(True, description="camera-motion compensation by the `track` backend: before each "
                             "frame, every track is moved from the last image into the new one with the frames' "
                             "camera poses and the last frame's depth (False: boxes stay in the image coordinates "
                             "they were observed in, as the reference; OCSort itself ignores this field)")


class OCSort:
    """OC-SORT tracker (Cao et al., CVPR 2023): `update` once per frame, in frame order."""

    def __init__(self, config: OCSortConfig | None = None) -> None:
        self.config = config or OCSortConfig()
        self.reset()

    def reset(self) -> None:
        """Forget every track; the next frame is frame 1 and ids start again at 1."""
        self.frame_count = 0
        self._tracks: list[_Tracklet] = []
        self._next_id = 1

    def copy(self) -> OCSort:
        """An independent copy of the tracker (every track's `_Tracklet.copy`; the frozen configuration
        shared): what a snapshot needs, in an eighth of `copy.deepcopy`'s time (6 tracks)."""
        new = copy.copy(self)
        new._tracks = [t.copy() for t in self._tracks]
        return new

    def warp(self, mapping: Callable[[np.ndarray], np.ndarray]) -> None:
        """Move every live track into the next frame's image coordinates (camera-motion compensation).

        Call between two `update`s. `mapping` takes an (N, 4) float array of (x0, y0, x1, y1) boxes in
        the last frame's image and returns their (N, 4) boxes in the next frame's image, with a row of
        NaN where a box cannot be mapped; it is called once, with every box of every track. Mapped per
        track: the filter's box (its centre velocity scaled by the box's change of size and its area
        velocity by the change of area; the covariance kept), the same for the state saved for ORU,
        the last observation and the observations OCM looks back to; the observed direction of motion
        is recomputed from the mapped observations when they hold the one it came from. A track with
        any box that cannot be mapped is dropped (it has no place in the new image). Ids, hits, ages and
        streaks are unchanged.
        """
        rows: list[np.ndarray] = []
        spans: list[tuple[_Tracklet, int, list[int]]] = []
        for t in self._tracks:
            state, saved = _z_to_box(t.kf.x), _z_to_box(t.saved[0])
            if state is None or saved is None:
                state = saved = np.full(4, np.nan)  # not a box: dropped below, as predict() would
            keys = sorted(t.observations)
            spans.append((t, len(rows), keys))
            rows += [state, saved, t.last_obs] + [t.observations[k] for k in keys]
        if not rows:
            return
        before = np.array(rows, dtype=np.float64)
        after = np.asarray(mapping(before.copy()), dtype=np.float64)
        if after.shape != before.shape:
            raise ValueError(f"warp mapping returned shape {after.shape} for boxes of shape {before.shape}")
        valid = np.isfinite(after).all(1) & (after[:, 2] > after[:, 0]) & (after[:, 3] > after[:, 1])
        kept = []
        for t, i, keys in spans:
            n = 3 + len(keys)
            if not valid[i:i + n].all():
                continue
            t.kf.x = _warp_state(t.kf.x, after[i])
            t.saved = (_warp_state(t.saved[0], after[i + 1]), t.saved[1])
            t.last_obs = after[i + 2].copy()
            t.observations = {k: after[i + 3 + j].copy() for j, k in enumerate(keys)}
            t.observations[t.last_frame] = t.last_obs  # the same observation, one object
            if t.velocity is not None:
                prev = next((t.observations[t.last_frame - dt] for dt in range(t.delta_t, 0, -1)
                             if t.last_frame - dt in t.observations), None)
                if prev is not None:
                    t.velocity = _direction(prev, t.last_obs)
            kept.append(t)
        self._tracks = kept

    def _gate(self, iou: np.ndarray, det_labels: list[str], trk_labels: list[str]) -> np.ndarray:
        """IoU with label-mismatched pairs zeroed when `match_labels` is set."""
        if self.config.match_labels and iou.size:
            same = np.array(det_labels, dtype=object)[:, None] == np.array(trk_labels, dtype=object)[None, :]
            iou = np.where(same, iou, 0.0)
        return iou

    def _associate(self, dets: np.ndarray, scores: np.ndarray, labels: list[str],
                   tracks: list[_Tracklet], preds: np.ndarray) -> tuple[list[tuple[int, int]], list[int], list[int]]:
        """First round: IoU with predictions plus the OCM term; (matches, unmatched dets, unmatched tracks)."""
        cfg = self.config
        n, m = len(dets), len(tracks)
        if n == 0 or m == 0:
            return [], list(range(n)), list(range(m))
        iou = self._gate(iou_matrix(dets, preds), labels, [t.label for t in tracks])
        above = iou > cfg.iou_threshold
        if above.sum(1).max() == 1 and above.sum(0).max() == 1:
            pairs = np.argwhere(above)  # unambiguous: no need for the assignment
        else:
            velocities = np.array([t.velocity if t.velocity is not None else (0.0, 0.0) for t in tracks])
            prev = np.array([t.previous_obs(self.frame_count) for t in tracks])
            directions = _direction(prev[None, :, :], dets[:, None, :])          # (n, m, 2)
            cos = np.clip(np.einsum("nmk,mk->nm", directions, velocities), -1.0, 1.0)
            consistency = (np.pi / 2 - np.abs(np.arccos(cos))) / np.pi            # in [-1/2, 1/2]
            gain = iou + cfg.inertia * consistency * scores[:, None]
            pairs = linear_assignment(-gain)
        matches = [(int(d), int(t)) for d, t in pairs if iou[d, t] >= cfg.iou_threshold]
        md, mt = {d for d, _ in matches}, {t for _, t in matches}
        return matches, [d for d in range(n) if d not in md], [t for t in range(m) if t not in mt]

    def _recover(self, dets: np.ndarray, labels: list[str], tracks: list[_Tracklet],
                 left_dets: list[int], left_trks: list[int]) -> list[tuple[int, int]]:
        """OCR: match left-over detections to left-over tracks' last observations by IoU."""
        if not left_dets or not left_trks:
            return []
        last = np.array([tracks[t].last_obs for t in left_trks])
        iou = self._gate(iou_matrix(dets[left_dets], last), [labels[d] for d in left_dets],
                         [tracks[t].label for t in left_trks])
        if iou.max() <= self.config.iou_threshold:
            return []
        pairs = linear_assignment(-iou)
        return [(left_dets[d], left_trks[t]) for d, t in pairs if iou[d, t] >= self.config.iou_threshold]

    def update(self, detections: list[Detection]) -> list[Track]:
        """Associate this frame's detections; the confirmed tracks matched this frame (see module doc)."""
        cfg = self.config
        self.frame_count += 1
        frame = self.frame_count
        kept = [d for d in detections if d.score >= cfg.det_thresh]
        dets = np.array([d.box for d in kept], dtype=np.float64).reshape(-1, 4)
        scores = np.array([d.score for d in kept], dtype=np.float64)
        labels = [d.label for d in kept]

        # Predict; drop tracks whose filter no longer describes a box (the reference drops NaN states).
        self._tracks = [t for t in self._tracks if t.predict() is not None]
        tracks = self._tracks
        preds = np.array([t.prediction for t in tracks], dtype=np.float64).reshape(-1, 4)

        matches, left_dets, left_trks = self._associate(dets, scores, labels, tracks, preds)
        if cfg.use_ocr:
            recovered = self._recover(dets, labels, tracks, left_dets, left_trks)
            matches += recovered
            rd, rt = {d for d, _ in recovered}, {t for _, t in recovered}
            left_dets = [d for d in left_dets if d not in rd]
            left_trks = [t for t in left_trks if t not in rt]

        for d, t in matches:
            tracks[t].update(kept[d], frame, cfg.use_oru)
        # Tracks in left_trks keep their prediction (predict() cleared their detection).
        for d in left_dets:
            tracks.append(_Tracklet(kept[d], frame, cfg.delta_t))

        out: list[Track] = []
        for t in tracks:  # creation order, so new ids follow birth order
            if t.time_since_update == 0:
                if t.id is None or not cfg.sticky_confirmation:
                    if not (t.hit_streak >= cfg.min_hits or frame <= cfg.min_hits):
                        continue
                if t.id is None:
                    t.id = self._next_id
                    self._next_id += 1
                out.append(self._track(t, t.last_obs, frame))
            elif cfg.return_coasting and t.id is not None and t.time_since_update <= cfg.max_age:
                box = t.prediction if t.prediction is not None else t.last_obs
                out.append(self._track(t, box, frame))
        self._tracks = [t for t in tracks if t.time_since_update <= cfg.max_age]
        return sorted(out, key=lambda tr: tr.id)

    @staticmethod
    def _track(t: _Tracklet, box: np.ndarray, frame: int) -> Track:
        """The public view of a tracklet."""
        assert t.id is not None
        b: Box = (float(box[0]), float(box[1]), float(box[2]), float(box[3]))
        return Track(id=t.id, box=b, age=frame - t.birth_frame, hits=t.hits,
                     time_since_update=t.time_since_update, detection=t.detection)


class NoTracker:
    """No tracking (the "tracking off" ablation): every kept detection gets a new id every frame."""

    def __init__(self, det_thresh: float = 0.3) -> None:
        if not 0.0 <= det_thresh <= 1.0:
            raise ValueError(f"det_thresh must be in [0, 1], got {det_thresh!r}")
        self.det_thresh = det_thresh
        self.reset()

    def reset(self) -> None:
        """Ids start again at 1."""
        self.frame_count = 0
        self._next_id = 1

    def update(self, detections: list[Detection]) -> list[Track]:
        """One fresh track (age 0, one hit) per detection scoring at least `det_thresh`, in input order."""
        self.frame_count += 1
        out = []
        for d in detections:
            if d.score >= self.det_thresh:
                out.append(Track(id=self._next_id, box=d.box, age=0, hits=1, time_since_update=0, detection=d))
                self._next_id += 1
        return out
