"""Camera-motion compensation of the `track` tool: `map_boxes` (the geometry), `OCSort.warp` (the seam)
and the OC-SORT backend on frames of the built-in simulator seen from a camera flying 5 m per frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mission import GeneratorRequest, generate_scenario
from mission.frame import CameraIntrinsics, CameraPose, Frame
from sim import BuiltinSimulator, SimConfig
from tools.backends.tracking import OCSortTrack, box_depths, map_boxes
from tools.ocsort import OCSort, OCSortConfig
from tools.toolkit import ToolConfig, Toolkit, ToolResources
from tools.types import Detection, Track, box_iou

K = CameraIntrinsics.from_fov(320, 240)


def det(cx: float, cy: float, w: float = 40.0, h: float = 40.0) -> Detection:
    return Detection((cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), 0.9, "car")


def id_of(tracks: list[Track], d: Detection | None) -> int | None:
    return next((t.id for t in tracks if d is not None and t.detection is d), None)


poses = st.builds(lambda x, y, z, yaw, pitch: CameraPose.from_angles(x, y, z, yaw, pitch),
                  st.floats(-100, 100), st.floats(-100, 100), st.floats(5, 60), st.floats(-math.pi, math.pi),
                  st.floats(-1.5, -0.4))


@st.composite
def image_boxes(draw: st.DrawFn, n_max: int = 6) -> np.ndarray:
    n = draw(st.integers(1, n_max))
    out = []
    for _ in range(n):
        x0, y0 = draw(st.floats(0, 300)), draw(st.floats(0, 220))
        out.append((x0, y0, x0 + draw(st.floats(2, 60)), y0 + draw(st.floats(2, 60))))
    return np.array(out)


# ----------------------------------------------------------------------------- geometry


@settings(max_examples=60, deadline=None)
@given(poses, image_boxes(), st.floats(1, 200), st.integers(0, 2**31 - 1))
def test_map_boxes_is_the_identity_when_the_camera_does_not_move(camera: CameraPose, boxes: np.ndarray,
                                                                 scale: float, seed: int) -> None:
    depth = (np.random.default_rng(seed).uniform(0.5, 1.5, (240, 320)) * scale).astype(np.float32)
    assert np.allclose(map_boxes(boxes, camera, K, depth, camera, K), boxes, atol=1e-6)


@settings(max_examples=60, deadline=None)
@given(poses, poses, image_boxes())
def test_map_boxes_round_trips_between_two_views_of_the_ground(a: CameraPose, b: CameraPose,
                                                               boxes: np.ndarray) -> None:
    """No depth in either image (all sky): boxes are placed on the ground plane z = 0, and mapping them
    into another view and back gives them again, wherever both views see them in front."""
    sky = np.full((240, 320), np.inf, dtype=np.float32)
    there = map_boxes(boxes, a, K, sky, b, K)
    ok = np.isfinite(there).all(1)
    assume(ok.any())
    back = map_boxes(there[ok], b, K, sky, a, K)
    assert np.allclose(back, boxes[ok], rtol=1e-6, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(poses, image_boxes(), st.floats(-20, 20), st.floats(-20, 20), st.floats(-20, 20), st.floats(2, 100))
def test_map_boxes_moves_a_box_at_measured_depth_to_where_the_point_projects(
        a: CameraPose, boxes: np.ndarray, dx: float, dy: float, dz: float, d: float) -> None:
    """A box centre at planar depth d (a fronto-parallel wall) goes where its 3D point projects in the
    moved camera, its size scaled by old depth over new."""
    wall = np.full((240, 320), d, dtype=np.float32)
    b = CameraPose(a.position + np.array([dx, dy, dz]), a.rotation)
    out = map_boxes(boxes, a, K, wall, b, K)
    cx, cy = (boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2
    ray = np.stack([(cx - K.cx) / K.fx, (cy - K.cy) / K.fy, np.ones(len(cx))], axis=1)
    points = a.position + (ray * d) @ a.rotation.T
    cam = b.world_to_camera(points)
    front = cam[:, 2] > 0.5
    assert np.isnan(out[~front]).all()
    f = front
    assert np.allclose((out[f, 0] + out[f, 2]) / 2, K.fx * cam[f, 0] / cam[f, 2] + K.cx, atol=1e-6)
    assert np.allclose((out[f, 1] + out[f, 3]) / 2, K.fy * cam[f, 1] / cam[f, 2] + K.cy, atol=1e-6)
    assert np.allclose(out[f, 2] - out[f, 0], (boxes[f, 2] - boxes[f, 0]) * d / cam[f, 2], rtol=1e-6)


def test_box_depths_take_the_median_of_the_middle_half_and_nan_outside_the_image() -> None:
    depth = np.full((240, 320), 40.0, dtype=np.float32)
    depth[100:110, 100:110] = 30.0                   # the object, in the middle half of the first box
    depth[:5, :] = np.inf                            # sky
    got = box_depths(np.array([[95, 95, 115, 115], [0, 0, 10, 3], [400, 10, 420, 30], [10, 10, 20, 20]]), depth)
    assert got[0] == pytest.approx(30.0) and np.isnan(got[1]) and np.isnan(got[2]) and got[3] == pytest.approx(40.0)


# ----------------------------------------------------------------------------- OCSort.warp


def test_warp_by_the_true_image_motion_keeps_ids_that_iou_alone_loses() -> None:
    """Two targets jump 60 px a frame (boxes 40 px: IoU 0): warped by that shift they keep their ids."""
    def run(warp: bool) -> list[tuple[int | None, int | None]]:
        tracker = OCSort()
        out = []
        for f in range(12):
            a, b = det(20 + 60 * f, 60), det(20 + 60 * f, 160)
            if warp and f:
                tracker.warp(lambda boxes: boxes + np.array([60.0, 0.0, 60.0, 0.0]))
            tracks = tracker.update([a, b])
            out.append((id_of(tracks, a), id_of(tracks, b)))
        return out

    assert set(run(True)) == {(1, 2)}
    plain = run(False)
    assert len({i for pair in plain for i in pair if i is not None}) > 2 and plain[-1] == (None, None)


def test_identity_warp_changes_nothing() -> None:
    rng = np.random.default_rng(3)
    plain, warped = OCSort(), OCSort()
    calls = 0

    def identity(boxes: np.ndarray) -> np.ndarray:
        nonlocal calls
        calls += 1
        return boxes

    for f in range(40):
        dets = [det(100 + 3 * f + rng.normal(0, 1), 80 + rng.normal(0, 1)),
                det(300 - 2 * f + rng.normal(0, 1), 90 + f + rng.normal(0, 1))]
        if f % 7 == 3:
            dets = dets[:1]  # the second target is missed now and then (OCR, ORU)
        warped.warp(identity)
        a, b = plain.update(dets), warped.update(dets)
        assert [(t.id, t.hits, t.age) for t in a] == [(t.id, t.hits, t.age) for t in b]
        assert np.allclose(np.reshape([t.box for t in a], (-1, 4)), np.reshape([t.box for t in b], (-1, 4)), atol=1e-6)
    assert calls == 39  # never called while there are no tracks (before the first frame)


def test_warp_drops_a_track_it_cannot_map_and_keeps_the_others_ids() -> None:
    tracker = OCSort()
    for _ in range(5):
        tracks = tracker.update([det(50, 50), det(200, 50)])
    assert [t.id for t in tracks] == [1, 2]

    def lose_left(boxes: np.ndarray) -> np.ndarray:
        out = boxes.copy()
        out[boxes[:, 0] < 100] = np.nan
        return out

    tracker.warp(lose_left)
    left, right = det(50, 50), det(200, 50)
    tracks = tracker.update([left, right])
    assert id_of(tracks, right) == 2 and id_of(tracks, left) is None  # a new, tentative track
    with pytest.raises(ValueError, match="shape"):
        tracker.warp(lambda boxes: boxes[:1])


# ----------------------------------------------------------------------------- backend on simulator frames

STEP_M, N_FRAMES = 5.0, 8


@pytest.fixture(scope="module")
def approach() -> tuple[list[Frame], list[dict[int, Detection]], int]:
    """A camera at 30 m, gimbal at -50 deg, flying 5 m per frame (10 m/s at 2 frames a second) towards a
    parked car (seed 50000); detections are the boxes of every car's visible pixels; the car's seg id."""
    scenario = generate_scenario(GeneratorRequest(seed=50000))
    sim = BuiltinSimulator(SimConfig(segmentation=True))
    sim.reset(scenario)
    try:
        cars = {o.seg_id: o.car for o in sim.truth_objects() if o.car is not None}
        sid, car = sorted(cars.items())[0]
        yaw = 0.3
        frames = []
        for k in range(N_FRAMES):
            back = 40.0 - STEP_M * k
            frames.append(sim.render(CameraPose.from_angles(car.centre[0] - back * math.cos(yaw),
                                                            car.centre[1] - back * math.sin(yaw), 30.0, yaw,
                                                            math.radians(-50.0))))
    finally:
        sim.close()
    dets = []
    for f in frames:
        assert f.seg is not None
        named = {}
        for s in np.unique(f.seg):
            if int(s) in cars:
                r, c = np.nonzero(f.seg == s)
                if len(r) >= 30:
                    named[int(s)] = Detection((float(c.min()), float(r.min()), float(c.max() + 1),
                                               float(r.max() + 1)), 0.9, "car")
        dets.append(named)
    assert all(sid in d for d in dets)
    return frames, dets, sid


def test_map_boxes_puts_a_parked_car_where_the_next_frame_sees_it(approach) -> None:
    frames, dets, sid = approach
    for a, b, da, db in zip(frames, frames[1:], dets, dets[1:]):
        moved = map_boxes(np.array([da[sid].box]), a.camera, a.intrinsics, a.depth, b.camera, b.intrinsics)[0]
        assert box_iou(da[sid].box, db[sid].box) < 0.1        # IoU alone cannot associate them
        assert box_iou(tuple(moved), db[sid].box) > 0.7       # after compensation it can


@pytest.mark.parametrize("ego_motion", [True, False])
def test_a_parked_car_keeps_one_track_id_with_compensation_and_loses_it_without(approach, ego_motion: bool) -> None:
    frames, dets, sid = approach
    backend = OCSortTrack(OCSortConfig(ego_motion=ego_motion), ToolResources())
    got = []
    for f, named in zip(frames, dets):
        got.append(id_of(backend(f, list(named.values())), named[sid]))
    if ego_motion:
        assert got == [got[0]] * N_FRAMES and got[0] is not None
    else:  # a new track every frame: output only while the sequence is young, never confirmed
        assert len(set(got[:3])) == 3 and got[3:] == [None] * (N_FRAMES - 3)


def test_backend_reset_forgets_the_last_view_and_a_repeated_view_is_not_warped(approach) -> None:
    frames, dets, sid = approach
    backend = OCSortTrack(None, ToolResources())
    assert backend.tracker.config.ego_motion  # the default
    for f, named in zip(frames[:3], dets[:3]):
        backend(f, list(named.values()))
    backend.reset()
    assert backend._last is None and backend.tracker.frame_count == 0
    f0 = frames[0]
    same = Frame(f0.index + 1, f0.t + 0.5, f0.rgb, f0.depth, f0.pose, CameraPose(f0.camera.position,
                                                                                 f0.camera.rotation), f0.intrinsics)
    for f in (f0, same, f0, same):  # the same view again and again: the track stays put
        out = backend(f, [dets[0][sid]])
    assert [t.id for t in out] == [1]


def test_track_options_select_ego_motion_through_the_toolkit() -> None:
    off = Toolkit(ToolConfig(options={"track/ocsort": {"ego_motion": False}})).fresh("track")
    on = Toolkit(ToolConfig()).fresh("track")
    assert not off.tracker.config.ego_motion and on.tracker.config.ego_motion
