"""OC-SORT (tools.ocsort): identities through motion, occlusion and crossings on synthetic boxes; births,
deaths, thresholds; the Hungarian assignment against brute force."""

from __future__ import annotations

import copy
import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from tools.ocsort import NoTracker, OCSort, OCSortConfig, _Tracklet, iou_matrix, linear_assignment
from tools.types import Detection, Track, box_iou


def det(cx: float, cy: float, w: float = 40.0, h: float = 40.0, score: float = 0.9, label: str = "car") -> Detection:
    """A detection centred at (cx, cy)."""
    return Detection((cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), score, label)


def ids(tracks: list[Track]) -> list[int]:
    return [t.id for t in tracks]


def who(tracks: list[Track], detections: dict[str, Detection]) -> dict[str, int]:
    """Which track id each named detection got this frame."""
    out = {}
    for name, d in detections.items():
        hit = [t.id for t in tracks if t.detection is d]
        assert len(hit) <= 1
        if hit:
            out[name] = hit[0]
    return out


def run_two(traj, seed: int, frames: int = 60, sd: float = 1.0, hide_b: range = range(0),
            config: OCSortConfig | None = None) -> list[dict[str, int]]:
    """Track two targets A and B along traj(f) -> (centre A, centre B), with Gaussian pixel noise,
    in a random order each frame; B is not detected in the frames of `hide_b`."""
    rng = np.random.default_rng(seed)
    tracker = OCSort(config)
    history = []
    for f in range(frames):
        named = {}
        for name, (cx, cy) in zip("AB", traj(f)):
            d = det(cx + rng.normal(0, sd), cy + rng.normal(0, sd))
            if not (name == "B" and f in hide_b):
                named[name] = d
        order = list(named.values())
        if rng.random() < 0.5:
            order.reverse()
        history.append(who(tracker.update(order), named))
    return history


# ----------------------------------------------------------------------------- single target


def test_linear_target_keeps_one_id_for_50_frames():
    rng = np.random.default_rng(0)
    tracker = OCSort()
    for f in range(50):
        d = det(100 + 4 * f + rng.normal(0, 1), 80 + 2 * f + rng.normal(0, 1))
        out = tracker.update([d])
        assert ids(out) == [1]
        (t,) = out
        assert t.detection is d and t.box == d.box
        assert (t.age, t.hits, t.time_since_update) == (f, f + 1, 0)


def occluded_run(position, config: OCSortConfig | None = None, hidden: range = range(20, 30),
                 frames: int = 45, sd: float = 1.0) -> list[list[Track]]:
    """One target at position(f), not detected in the `hidden` frames."""
    rng = np.random.default_rng(1)
    tracker = OCSort(config)
    out = []
    for f in range(frames):
        cx, cy = position(f)
        dets = [] if f in hidden else [det(cx + rng.normal(0, sd), cy + rng.normal(0, sd))]
        out.append(tracker.update(dets))
    return out


def test_identity_persists_through_10_frame_occlusion():
    out = occluded_run(lambda f: (100 + 5 * f, 200 + 1 * f))
    assert all(ids(o) == [1] for o in out[:20])
    assert all(o == [] for o in out[20:30])  # coasting tracks are not returned by default
    assert all(ids(o) == [1] for o in out[30:])  # re-found at once (sticky confirmation)
    assert out[30][0].hits == 21 and out[30][0].age == 30


def test_occlusion_with_coasting_tracks_returned():
    out = occluded_run(lambda f: (100 + 5 * f, 200), OCSortConfig(return_coasting=True))
    for f in range(20, 30):
        (t,) = out[f]
        assert t.id == 1 and t.detection is None and t.time_since_update == f - 19
        assert abs((t.box[0] + t.box[2]) / 2 - (100 + 5 * f)) < 5  # the filter's prediction follows the target
    assert out[30][0].detection is not None and out[30][0].time_since_update == 0


def test_target_that_stopped_while_hidden_is_recovered_by_ocr():
    def stops(f: int) -> tuple[float, float]:
        return (100 + 5 * min(f, 20), 200)  # stands still from frame 20, hidden 20-29

    # The filter predicts it 50 px further on (IoU 0 with the 40 px box): only OCR, which matches
    # against the last observation, finds it again.
    assert all(ids(o) == [1] for o in occluded_run(stops)[30:])
    without_ocr = occluded_run(stops, OCSortConfig(use_ocr=False))
    assert all(o == [] for o in without_ocr[30:33]) and ids(without_ocr[33]) == [2]


def test_reappearance_far_from_prediction_gets_a_new_id_and_the_old_track_dies():
    def jumps(f: int) -> tuple[float, float]:
        return (100 + 5 * f, 200) if f < 20 else (400 + 5 * f, 450)

    config = OCSortConfig(max_age=8, return_coasting=True)
    out = occluded_run(jumps, config, hidden=range(20, 30))
    assert all(ids(o) == [1] for o in out[20:28])  # track 1 coasts for max_age frames (20..27) ...
    assert out[28] == [] and out[29] == []  # ... and is gone after max_age + 1 misses
    assert all(o == [] for o in out[30:33])  # the new target must earn its min_hits first
    assert all(ids(o) == [2] for o in out[33:])


def test_oru_re_updates_along_the_virtual_trajectory():
    """After a gap, ORU leaves the filter exactly as if the interpolated boxes had been observed."""
    def x_at(f: int) -> float:
        return 100 + 5 * min(f, 19) + 2.5 * max(0, f - 19)  # slows down while hidden (frames 20-29)

    def predicted_after_gap(use_oru: bool, fill_gap: bool) -> np.ndarray:
        tracker = OCSort(OCSortConfig(use_oru=use_oru, return_coasting=True))
        a, b = x_at(19), x_at(30)
        for f in range(31):
            if 20 <= f < 30:
                dets = [det(a + (b - a) * (f - 19) / 11, 200, 80, 60)] if fill_gap else []
            else:
                dets = [det(x_at(f), 200, 80, 60)]
            assert ids(tracker.update(dets)) == [1]  # coasting included
        (t,) = tracker.update([])  # the filter's prediction for frame 31
        return np.array(t.box)

    virtual = predicted_after_gap(True, fill_gap=True)
    np.testing.assert_allclose(predicted_after_gap(True, fill_gap=False), virtual, atol=1e-6)
    assert np.abs(predicted_after_gap(False, fill_gap=False) - virtual).max() > 0.1


# ----------------------------------------------------------------------------- two targets


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("hidden", [False, True], ids=["visible", "b-hidden-at-crossing"])
def test_crossing_targets_keep_ids(seed, hidden):
    def x_shape(f: int) -> tuple[tuple[float, float], tuple[float, float]]:
        return (100 + 5 * f, 100 + 5 * f), (400 - 5 * f, 100 + 5 * f)  # equal boxes meet at frame 30

    hist = run_two(x_shape, seed, hide_b=range(27, 34) if hidden else range(0))
    before = hist[22]
    assert sorted(before) == ["A", "B"] and before["A"] != before["B"]
    # At frame 30 the two boxes coincide (up to noise): which is which is undecidable there.
    assert all(h == before for h in hist[3:27]) and all(h == before for h in hist[38:])
    if not hidden:
        assert all(h == before for h in hist[34:])
    assert sorted({i for h in hist for i in h.values()}) == [1, 2]


@pytest.mark.parametrize("seed", range(5))
def test_targets_passing_close_in_parallel_keep_ids(seed):
    def opposite(f: int):
        return (100 + 6 * f, 200), (460 - 6 * f, 228)  # lanes 28 px apart, 40 px boxes overlap

    def side_by_side(f: int):
        return (100 + 5 * f, 200), (100 + 5 * f, 222)  # same speed, IoU(A, B) 0.29 all along

    for traj in (opposite, side_by_side):
        hist = run_two(traj, seed, sd=2.0)
        assert all(h == hist[0] for h in hist) and sorted(hist[0].values()) == [1, 2]


def test_ocm_direction_term_breaks_an_iou_tie():
    """Two tracks predicted at the same box: the direction of motion decides which detection is whose."""
    right, down = det(125, 100), det(120, 105)

    def assign(inertia: float, order: list[Detection]) -> dict[str, Detection]:
        tracker = OCSort(OCSortConfig(inertia=inertia))
        tracker.frame_count = 10
        a = _Tracklet(det(80, 100), 7, delta_t=3)    # came from the left, moving right
        b = _Tracklet(det(120, 60), 7, delta_t=3)    # came from above, moving down
        a.velocity, b.velocity = np.array([1.0, 0.0]), np.array([0.0, 1.0])
        preds = np.array([det(120, 100).box] * 2)
        boxes = np.array([d.box for d in order])
        matches, _, _ = tracker._associate(boxes, np.full(2, 0.9), ["car"] * 2, [a, b], preds)
        return {"ab"[t]: order[d] for d, t in matches}

    for order in ([right, down], [down, right]):
        assert assign(0.2, order) == {"a": right, "b": down}
    assert {assign(0.0, order)["a"] is right for order in ([right, down], [down, right])} == {True, False}


# ----------------------------------------------------------------------------- births and deaths


def test_births_need_min_hits_after_the_first_frames():
    tracker = OCSort()
    a = lambda f: det(100 + 2 * f, 100)  # noqa: E731
    b = lambda f: det(300, 300 + 2 * f)  # noqa: E731
    for f in range(1, 4):  # frame_count <= min_hits: output at once
        assert ids(tracker.update([a(f)] + ([det(500, 100)] if f == 2 else []))) == [1] + ([2] if f == 2 else [])
    assert ids(tracker.update([a(4)])) == [1]
    assert ids(tracker.update([a(5), det(600, 400)])) == [1]  # one-frame clutter: never output, no id
    for f in range(6, 9):  # B born at frame 6: matched at 7, 8, 9 -> confirmed on frame 9
        assert ids(tracker.update([a(f), b(f)])) == [1]
    out = tracker.update([a(9), b(9)])
    assert ids(out) == [1, 3]  # id 2 went to the early-frame track, none to the clutter
    assert out[1].hits == 4 and out[1].age == 3
    tracker.update([a(10)])
    assert ids(tracker.update([a(11), b(11)])) == [1, 3]  # confirmed tracks stay confirmed


def test_reference_confirmation_rule_without_sticky():
    tracker = OCSort(OCSortConfig(sticky_confirmation=False))
    for f in range(10):
        assert ids(tracker.update([det(100, 100)])) == [1]
    tracker.update([])
    for _ in range(2):  # re-found: output again on its min_hits-th consecutive hit
        assert tracker.update([det(100, 100)]) == []
    assert ids(tracker.update([det(100, 100)])) == [1]


@pytest.mark.parametrize("missed, same_id", [(5, True), (6, False)])
def test_death_after_max_age(missed, same_id):
    tracker = OCSort(OCSortConfig(max_age=5, return_coasting=True))
    for _ in range(10):
        assert ids(tracker.update([det(100, 100)])) == [1]
    for k in range(1, missed + 1):
        out = tracker.update([])
        assert ids(out) == ([1] if k <= 5 else [])
    out = tracker.update([det(100, 100)])
    if same_id:
        assert ids(out) == [1] and out[0].hits == 11
    else:
        assert out == []
        for _ in range(3):
            out = tracker.update([det(100, 100)])
        assert ids(out) == [2]


def test_tentative_tracks_are_not_returned_as_coasting():
    tracker = OCSort(OCSortConfig(return_coasting=True))
    for _ in range(4):
        tracker.update([])
    tracker.update([det(100, 100)])
    assert tracker.update([]) == []


# ----------------------------------------------------------------------------- inputs, options, resets


def test_low_score_detections_are_ignored():
    tracker = OCSort()
    assert tracker.update([det(100, 100, score=0.29)]) == []
    out = tracker.update([det(100, 100, score=0.3), det(300, 300, score=0.1)])
    assert ids(out) == [1] and out[0].detection.score == 0.3
    for _ in range(5):
        assert ids(tracker.update([det(100, 100, score=0.95)])) == [1]
    assert tracker.update([det(100, 100, score=0.2)]) == []  # low score: the track coasts
    assert ids(tracker.update([det(100, 100)])) == [1]


def test_empty_frames_are_fine():
    tracker = OCSort(OCSortConfig(return_coasting=True))
    for _ in range(3):
        assert tracker.update([]) == []
    assert ids(tracker.update([det(100, 100)])) == []  # frame 4 > min_hits: a tentative track
    for _ in range(40):
        assert tracker.update([]) == []
    assert tracker.frame_count == 44 and tracker._tracks == []


def test_reset_restarts_ids_and_frames():
    tracker = OCSort()
    for f in range(5):
        tracker.update([det(100 + f, 100), det(300, 300 + f)])
    assert tracker.frame_count == 5
    tracker.reset()
    assert tracker.frame_count == 0
    assert ids(tracker.update([det(500, 500)])) == [1]


def test_deterministic():
    def crossing(f: int):
        return (100 + 5 * f, 100 + 5 * f), (400 - 5 * f, 100 + 5 * f)

    assert run_two(crossing, 3, sd=3.0) == run_two(crossing, 3, sd=3.0)


def test_match_labels_keeps_classes_apart():
    frames = [[det(100 + 2 * f, 100, label="car")] if f < 10 else [det(100 + 2 * f, 100, label="person")]
              for f in range(14)]
    agnostic, aware = OCSort(), OCSort(OCSortConfig(match_labels=True))
    out_agnostic = [agnostic.update(d) for d in frames]
    out_aware = [aware.update(d) for d in frames]
    assert all(ids(o) == [1] for o in out_agnostic)
    assert out_aware[10:13] == [[], [], []] and ids(out_aware[13]) == [2]


def test_config_is_validated():
    with pytest.raises(ValidationError):
        OCSortConfig(iou_threshold=0)
    with pytest.raises(ValidationError):
        OCSortConfig(delta_t=0)
    with pytest.raises(ValidationError):
        OCSortConfig(max_hits=3)  # unknown option
    assert OCSortConfig().model_dump() == OCSortConfig.model_validate(OCSortConfig().model_dump()).model_dump()


def test_no_tracker_gives_fresh_ids():
    tracker = NoTracker()
    a, b, weak = det(100, 100), det(300, 300), det(500, 500, score=0.1)
    out1 = tracker.update([a, b, weak])
    out2 = tracker.update([a, b])
    assert ids(out1) == [1, 2] and ids(out2) == [3, 4]
    assert [t.detection for t in out2] == [a, b] and all(t.age == 0 and t.hits == 1 for t in out2)
    assert tracker.update([]) == []
    tracker.reset()
    assert ids(tracker.update([a])) == [1]
    with pytest.raises(ValueError):
        NoTracker(det_thresh=1.5)


# ----------------------------------------------------------------------------- assignment and geometry


def brute_force_min(cost: np.ndarray) -> float:
    n, m = cost.shape
    if n == 0 or m == 0:
        return 0.0
    if n <= m:
        return min(sum(cost[i, p[i]] for i in range(n)) for p in itertools.permutations(range(m), n))
    return min(sum(cost[p[j], j] for j in range(m)) for p in itertools.permutations(range(n), m))


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 5), st.integers(0, 5), st.data())
def test_hungarian_matches_brute_force(n, m, data):
    values = st.one_of(st.integers(-5, 5).map(float),  # many ties
                       st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False))
    cost = np.array(data.draw(st.lists(values, min_size=n * m, max_size=n * m)), dtype=np.float64).reshape(n, m)
    pairs = linear_assignment(cost)
    assert pairs.shape == (min(n, m), 2)
    assert len(set(pairs[:, 0])) == len(pairs) == len(set(pairs[:, 1]))
    assert all(0 <= r < n and 0 <= c < m for r, c in pairs)
    assert list(pairs[:, 0]) == sorted(pairs[:, 0])
    total = float(cost[pairs[:, 0], pairs[:, 1]].sum()) if len(pairs) else 0.0
    assert total == pytest.approx(brute_force_min(cost), abs=1e-6)


def test_hungarian_known_case_and_errors():
    cost = np.array([[4.0, 1.0, 3.0], [2.0, 0.0, 5.0], [3.0, 2.0, 2.0]])
    assert linear_assignment(cost).tolist() == [[0, 1], [1, 0], [2, 2]]
    assert linear_assignment(cost.T).tolist() == [[0, 1], [1, 0], [2, 2]]
    assert linear_assignment(np.zeros((0, 3))).shape == (0, 2)
    with pytest.raises(ValueError):
        linear_assignment(np.array([[1.0, np.nan]]))
    with pytest.raises(ValueError):
        linear_assignment(np.zeros(3))


def test_iou_matrix_matches_box_iou():
    rng = np.random.default_rng(5)
    xy = rng.uniform(0, 100, size=(12, 2))
    wh = rng.uniform(1, 50, size=(12, 2))
    boxes = np.hstack([xy, xy + wh])
    m = iou_matrix(boxes[:5], boxes[5:])
    for i, j in itertools.product(range(5), range(7)):
        assert m[i, j] == pytest.approx(box_iou(tuple(boxes[i]), tuple(boxes[5 + j])))
    assert iou_matrix(np.empty((0, 4)), boxes).shape == (0, 12)


def _frames(rng: np.random.Generator, n: int) -> list[list[Detection]]:
    """n frames of up to 6 cars drifting, each seen in 3 frames of 4 (tracks coast, die, come back)."""
    starts = rng.uniform(60, 260, (6, 2))
    vel = rng.normal(0, 3, (6, 2))
    return [[det(*(starts[i] + f * vel[i] + rng.normal(0, 1.5, 2)), score=float(rng.uniform(0.2, 1.0)))
             for i in range(6) if rng.random() < 0.75] for f in range(n)]


def _signature(tracks: list[Track]) -> list[tuple]:
    return [(t.id, tuple(t.box), t.age, t.hits, t.time_since_update) for t in tracks]


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 25))
def test_copy_continues_as_a_deep_copy_and_shares_nothing_that_changes(seed, at) -> None:
    frames = _frames(np.random.default_rng(seed), 40)
    tracker = OCSort()
    for dets in frames[:at]:
        tracker.update(dets)
    deep = copy.deepcopy(tracker)
    quick = tracker.copy()
    quick.warp(lambda boxes: boxes + np.array([5.0, -3.0, 5.0, -3.0]))  # changed in place; the original not
    for dets in frames[at:]:
        quick.update(dets)
    same = tracker.copy()
    for dets in frames[at:]:
        assert _signature(tracker.update(dets)) == _signature(deep.update(dets)) == _signature(same.update(dets))
