"""Backends of `track`: OC-SORT (default) and none (every detection a new object, the ablation).

The OC-SORT backend compensates the camera's motion (`OCSortConfig.ego_motion`, on by default):
from a UAV at 2 frames a second the image moves several metres' worth between frames, so the same
parked car's boxes in two consecutive frames barely overlap and IoU association loses it. Before
each frame the backend moves every track from the last image into the new one (`OCSort.warp`) with
`map_boxes`, which is exact up to the depth noise since both camera poses and the last depth image
are known (the idea of BoT-SORT's camera-motion compensation, without estimating the motion).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from mission.camera import backproject, project, rays
from mission.frame import CameraIntrinsics, CameraPose, Frame

from ..ocsort import NoTracker, OCSort, OCSortConfig
from ..registry import backend
from ..toolkit import ToolResources
from ..types import Detection, Track

#: Height of the ground (ENU z, m) assumed for a box with no depth behind it in the last image (out of
#: view, or sky): the design guide's world has its ground at z = 0.
GROUND_Z_M = 0.0
#: Least planar depth (m) of a mapped point in the new camera; nearer or behind: the box cannot be mapped.
MIN_DEPTH_M = 0.5


#: Depth samples per box side: a SAMPLES x SAMPLES grid over the middle half of the box.
SAMPLES = 5


def box_depths(boxes: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Planar depth (m) behind each (x0, y0, x1, y1) box: the median of the finite depths at a
    `SAMPLES` x `SAMPLES` grid of points spread over the box's middle half (half its width and height
    about its centre), those inside the image; NaN where none is finite (out of the image, or sky)."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    h, w = depth.shape
    f = 0.25 + 0.5 * (np.arange(SAMPLES) + 0.5) / SAMPLES
    xs = b[:, 0, None] + (b[:, 2] - b[:, 0])[:, None] * f        # (N, S)
    ys = b[:, 1, None] + (b[:, 3] - b[:, 1])[:, None] * f
    with np.errstate(invalid="ignore"):
        cols = np.floor(xs)[:, None, :].repeat(SAMPLES, 1)       # (N, S, S)
        rows = np.floor(ys)[:, :, None].repeat(SAMPLES, 2)
    inside = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    vals = np.full(cols.shape, np.nan)
    vals[inside] = depth[rows[inside].astype(np.int64), cols[inside].astype(np.int64)]
    vals[~(np.isfinite(vals) & (vals > 0))] = np.nan
    vals = np.sort(vals.reshape(len(b), -1), axis=1)              # NaN last
    k = np.isfinite(vals).sum(1)
    lo, hi = np.maximum(k - 1, 0) // 2, np.maximum(k, 1) // 2      # the middle one or two of the k finite
    med = (np.take_along_axis(vals, lo[:, None], 1) + np.take_along_axis(vals, hi[:, None], 1))[:, 0] / 2
    return np.where(k > 0, med, np.nan)


def map_boxes(boxes: np.ndarray, camera: CameraPose, intrinsics: CameraIntrinsics, depth: np.ndarray,
              new_camera: CameraPose, new_intrinsics: CameraIntrinsics, ground_z: float = GROUND_Z_M) -> np.ndarray:
    """Boxes (N x 4, x0 y0 x1 y1) of one image mapped into the image of another camera pose.

    Each box's centre is back-projected (`mission.camera.backproject`) at the depth behind it in the
    first image (`box_depths`; where there is none, where the ray through the centre meets the ground
    plane z = `ground_z`), and that 3D point projected into the new camera (`mission.camera.project`);
    width and height are scaled by the ratio of the point's planar depths, first over new. Exact for a
    static object facing the camera, up to the depth noise; the viewing-angle change of the box's shape
    is ignored. Rows are NaN where the point has no depth (a ray above the horizon) or lies less than
    `MIN_DEPTH_M` in front of the new camera. The identity when the two views are the same.
    """
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if len(b) == 0:
        return b.copy()
    cx, cy = (b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2
    u, v = cx - 0.5, cy - 0.5  # image point (x, y) is the centre of "pixel" (x - 0.5, y - 0.5)
    d = box_depths(b, depth)
    none = ~np.isfinite(d)
    if none.any():  # along the ray (planar depth t: point = position + t * R @ ray) down to the ground
        down = (rays(intrinsics, u[none], v[none]) @ camera.rotation.T)[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ground_z - camera.position[2]) / down
        d[none] = np.where(t > 0, t, np.nan)
    points = backproject(camera, intrinsics, u, v, d)
    uv, _ = project(new_camera, new_intrinsics, points, min_depth=MIN_DEPTH_M)
    new_d = new_camera.world_to_camera(points)[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = d / new_d
    hw, hh = (b[:, 2] - b[:, 0]) * scale / 2, (b[:, 3] - b[:, 1]) * scale / 2
    out = np.stack([uv[:, 0] - hw, uv[:, 1] - hh, uv[:, 0] + hw, uv[:, 1] + hh], axis=1)
    out[~np.isfinite(out).all(1)] = np.nan
    return out


@dataclass(frozen=True)
class _View:
    """What the next frame's compensation needs of the last one: its camera and a copy of its depth."""

    camera: CameraPose
    intrinsics: CameraIntrinsics
    depth: np.ndarray

    def same_as(self, frame: Frame) -> bool:
        return (self.intrinsics == frame.intrinsics and np.array_equal(self.camera.position, frame.camera.position)
                and np.array_equal(self.camera.rotation, frame.camera.rotation))


@backend("track", "ocsort", options=OCSortConfig)
class OCSortTrack:
    """OC-SORT (Cao et al., CVPR 2023): Kalman boxes with observation-centric re-update, momentum, recovery;
    with `ego_motion`, tracks are moved by the camera's motion (known poses and depth) before each frame."""

    def __init__(self, options: OCSortConfig | None, resources: ToolResources) -> None:
        self.tracker = OCSort(options or OCSortConfig())
        self._last: _View | None = None

    def __call__(self, frame: Frame, detections: list[Detection]) -> list[Track]:
        last = self._last
        if self.tracker.config.ego_motion and last is not None and not last.same_as(frame):
            self.tracker.warp(lambda boxes: map_boxes(boxes, last.camera, last.intrinsics, last.depth,
                                                      frame.camera, frame.intrinsics))
        tracks = self.tracker.update(detections)
        if self.tracker.config.ego_motion:  # a copy: a frame's buffers may be reused for the next frame
            depth = np.array(frame.depth, dtype=np.float32, copy=True)
            depth.flags.writeable = False  # never written: snapshots share it
            self._last = _View(frame.camera, frame.intrinsics, depth)
        return tracks

    def reset(self) -> None:
        self.tracker.reset()
        self._last = None

    def snapshot(self) -> object:
        """The tracks, copied, and the last view, which is immutable (for `restore`)."""
        return self.tracker.copy(), self._last

    def restore(self, state: object) -> None:
        tracker, self._last = state  # type: ignore[misc]
        self.tracker = tracker.copy()


@backend("track", "none")
class NoTrack:
    """Tracking off: every detection is a new object with a fresh id."""

    def __init__(self, options: None, resources: ToolResources) -> None:
        self.tracker = NoTracker()

    def __call__(self, frame: Frame, detections: list[Detection]) -> list[Track]:
        return self.tracker.update(detections)

    def reset(self) -> None:
        self.tracker.reset()

    def snapshot(self) -> object:
        """The id counter, copied (for `restore`)."""
        return copy.deepcopy(self.tracker)

    def restore(self, state: object) -> None:
        self.tracker = copy.deepcopy(state)  # type: ignore[assignment]
