"""Track-id scoring against true cars: the matching, and the counts behind id share, switches and merges."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.track_scoring import TrackCounts, TrackTally, nearest_first

CARS = [(0.0, 0.0, 0.75), (20.0, 0.0, 0.75), (0.0, 20.0, 0.75)]


def _near(car: int, dx: float = 0.5) -> np.ndarray:
    return np.array(CARS[car]) + (dx, 0.0, 0.0)


coords = st.floats(-30, 30, allow_nan=False)
points = st.lists(st.tuples(coords, coords, st.just(0.0)).map(np.array), max_size=8)
centres = st.lists(st.tuples(coords, coords, st.just(0.0)).map(np.array), max_size=6)


@settings(max_examples=200, deadline=None)
@given(points, centres, st.floats(0.5, 20))
def test_nearest_first_is_a_maximal_one_to_one_matching_within_the_radius(pts, cs, radius) -> None:
    m = nearest_first(pts, cs, radius)
    assert len(set(m.values())) == len(m)                        # each centre at most once
    assert all(np.linalg.norm(pts[i] - cs[j]) <= radius for i, j in m.items())
    free = set(range(len(cs))) - set(m.values())
    for i, p in enumerate(pts):                                   # nothing left that could still be paired
        if i not in m:
            assert all(np.linalg.norm(p - cs[j]) > radius for j in free)


def test_nearest_first_pairs_the_closest_first_and_skips_missing_points() -> None:
    cs = [np.array([0.0, 0.0, 0.0])]
    assert nearest_first([np.array([2.0, 0, 0]), None, np.array([1.0, 0, 0])], cs, 3.0) == {2: 0}


def test_a_steady_track_has_no_switches_and_one_id_per_car() -> None:
    tally = TrackTally(CARS)
    for _ in range(5):
        tally.add([_near(0), _near(1)], [7, 8])
    c = tally.counts()
    assert (c.obs, c.with_id, c.matched, c.pairs, c.switches) == (10, 10, 10, 8, 0)
    assert c.fragmentation == 1.0 and c.false_merge_rate == 0.0 and c.id_share == 1.0


def test_switches_fragmentation_and_merges_are_counted() -> None:
    tally = TrackTally(CARS)
    tally.add([_near(0)], [1])
    tally.add([_near(0)], [None])          # a gap: no pair across it
    tally.add([_near(0)], [2])             # a pair (None, 2) does not count; (1, None) neither
    tally.add([_near(0), _near(1)], [2, 2])  # id 2 now on two cars: a false merge
    tally.add([_near(0), np.array([90.0, 90, 0])], [3, 5])  # a switch 2 -> 3; an unmatched observation
    c = tally.counts()
    assert (c.obs, c.with_id, c.matched, c.matched_with_id) == (7, 6, 6, 5)
    assert (c.pairs, c.switches) == (2, 1)           # car 0: (2, 2) and (2, 3)
    assert (c.cars_with_id, c.ids_over_cars) == (2, 4)  # car 0: ids 1, 2, 3; car 1: id 2
    assert (c.ids, c.merged_ids) == (3, 1)
    doc = c.document()
    assert doc["switch_rate"] == 0.5 and doc["id_share"] == round(6 / 7, 4) and doc["fragmentation"] == 2.0


@settings(max_examples=100, deadline=None)
@given(st.lists(st.lists(st.one_of(st.none(), st.integers(0, 4)), min_size=3, max_size=3), max_size=12),
       st.permutations(range(5)))
def test_counts_do_not_depend_on_the_names_of_the_ids(frames, perm) -> None:
    a, b = TrackTally(CARS), TrackTally(CARS)
    for ids in frames:
        pts = [_near(k) for k in range(3)]
        a.add(pts, ids)
        b.add(pts, [None if t is None else perm[t] for t in ids])
    assert a.counts() == b.counts()


def test_pooling_adds_counts_and_the_empty_figures_are_none() -> None:
    empty = TrackCounts()
    assert empty.document()["id_share"] is None and empty.switch_rate is None
    one = TrackTally(CARS)
    one.add([_near(0)], [1])
    pooled = TrackCounts()
    pooled.add(one.counts())
    pooled.add(one.counts())
    assert (pooled.obs, pooled.matched_with_id) == (2, 2)


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="2 points but 1 track ids"):
        TrackTally(CARS).add([_near(0), _near(1)], [1])
    with pytest.raises(ValueError, match="radius_m"):
        TrackTally(CARS, radius_m=0)
