"""The world model: filter, association, attribute beliefs, belief map, world-reasoning rules, reports."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import mission
from grid import FrameObservations, Observation
from mission.frame import CameraPose, Pose
from mission.maps import BEV_CLASSES, BEVMap, GridSpec, OccupancyGrid, PriorMaps
from tools.types import Detection, Point3D, ScoredLabels
from worldmodel import (AttributeBelief, BeliefMap, ConfusionModel, CoverageMap, PositionFilter, WorldKnowledge,
                        WorldModel, WorldModelConfig, apply_rules)
from worldmodel.reasoning import (car_on_the_ground, drop_infeasible_points, inside_the_world,
                                  not_inside_a_structure, not_inside_static_voxels)

CAMERA = CameraPose.from_angles(0, 0, 30, 0, -1.0)
POSE = Pose(0.0, 0.0, 30.0, 0.0)


def scenario(priors: dict[str, float] | None = None) -> mission.Scenario:
    return mission.parse_scenario({
        "format": "neusis-scenario/1",
        "mission": {"start": {"x": 0, "y": 0}, "eois": [{"id": "e1", "description": "a red SUV"}],
                    "aois": [{"id": "a", "polygon": [[0, 0], [40, 0], [40, 40], [0, 40]], "priors": priors or {"e1": 0.6}},
                             {"id": "b", "polygon": [[-40, -40], [-1, -40], [-1, -1], [-40, -1]], "priors": {"e1": 0.3}}]},
        "world": {"seed": 1, "generate": False, "size_m": 200, "cars": [{"id": "c1", "type": "suv", "color": "red",
                                                                          "x": 20, "y": 20}]},
        "truth": {"e1": "c1"},
    })


def knowledge(s: mission.Scenario | None = None) -> WorldKnowledge:
    """A 200 m world: grass, a building on x, y in [50, 60], a fence voxel column at (-20, 20)."""
    grid = GridSpec(-100.0, -100.0, 1.0, 200, 200)
    classes = np.zeros((200, 200), dtype=np.uint8)
    classes[150:160, 150:160] = BEV_CLASSES.index("building")
    occ = np.zeros((10, 200, 200), dtype=bool)
    occ[:6, 150:160, 150:160] = True
    occ[:2, 120, 80] = True  # a fence post at x = -20, y = 20
    maps = PriorMaps(BEVMap(grid, classes), OccupancyGrid(grid, 0.0, 1.0, occ))
    return WorldKnowledge.from_scenario(s or scenario(), maps)


def point(x: float, y: float, z: float = 0.9, sd: float = 1.0, samples: np.ndarray | None = None) -> Point3D:
    return Point3D(np.array([x, y, z]), np.diag([sd ** 2, sd ** 2, 0.25]), 50, "pointcloud", samples=samples)


def obs(k: int, p: Point3D, colors: dict[str, float] | None = None, types: dict[str, float] | None = None,
        track: int | None = None, box: tuple[float, float, float, float] = (10, 10, 30, 25)) -> Observation:
    return Observation(k, 0.5 * k, Detection(box, 0.9, "car"), p,
                       ScoredLabels(colors) if colors else None, ScoredLabels(types) if types else None, track,
                       {}, CAMERA, POSE)


def frame(k: int, *observations: Observation) -> FrameObservations:
    return FrameObservations(k, 0.5 * k, CAMERA, POSE, tuple(observations))


RED = {"red": 0.9, "orange": 0.1}
SUV = {"suv": 0.9, "sedan": 0.1}


# ---------------------------------------------------------------------------------------- filter

def test_kalman_converges_on_a_static_target_within_its_covariance() -> None:
    rng = np.random.default_rng(0)
    truth = np.array([12.0, -3.0, 0.8])
    R = np.diag([1.0, 4.0, 0.25])
    nees, errs = [], []
    for trial in range(300):
        f = PositionFilter.start(truth + rng.multivariate_normal(np.zeros(3), R), R, 0.0, q=0.0)
        for k in range(1, 20):
            f.predict(0.5 * k)
            f.update(truth + rng.multivariate_normal(np.zeros(3), R), R)
        e = f.x - truth
        nees.append(float(e @ np.linalg.solve(f.P, e)))
        errs.append(e)
    assert np.mean(nees) == pytest.approx(3.0, abs=0.4)  # consistent: errors as large as P says, on average
    np.testing.assert_allclose(f.P, R / 20, rtol=1e-6)  # the variance falls as 1/n with no process noise
    assert np.std(np.array(errs)[:, 1]) == pytest.approx(math.sqrt(4.0 / 20), rel=0.15)


def test_process_noise_grows_the_covariance_between_updates() -> None:
    f = PositionFilter.start(np.zeros(3), np.eye(3), 0.0, q=0.1)
    f.predict(10.0)
    np.testing.assert_allclose(f.P, 2.0 * np.eye(3))
    assert f.mahalanobis2(np.array([2.0, 0, 0]), np.eye(3)) == pytest.approx(4.0 / 3.0)


# ---------------------------------------------------------------------------------- association

def revisits(wm: WorldModel) -> None:
    """The same car (20, 20) seen on a first pass (track 4) and, 60 s later, a second (track 17)."""
    rng = np.random.default_rng(1)
    for k in range(1, 6):
        wm.update(frame(k, obs(k, point(*(np.array([20.0, 20.0]) + rng.normal(0, 0.5, 2))), RED, SUV, track=4)))
    for k in range(120, 125):
        wm.update(frame(k, obs(k, point(*(np.array([20.0, 20.0]) + rng.normal(0, 0.5, 2))), RED, SUV, track=17)))


@pytest.mark.parametrize("mode, objects", [("bayesian", 1), ("naive", 1)])
def test_the_same_car_on_two_passes_is_one_object(mode: str, objects: int) -> None:
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig(mode=mode))
    revisits(wm)
    assert len(wm.objects) == objects
    [o] = wm.objects.values()
    assert o.n == 10 and o.track_ids == {4, 17} and math.dist(o.position[:2], (20, 20)) < 0.5


def test_two_cars_side_by_side_stay_two_objects_even_with_a_reused_track_id() -> None:
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig())
    for k in range(1, 6):
        wm.update(frame(k, obs(k, point(20, 20, sd=0.5), RED, SUV, track=1),
                        obs(k, point(26, 20, sd=0.5), {"blue": 1.0}, {"sedan": 1.0}, track=2, box=(40, 10, 60, 25))))
    wm.update(frame(9, obs(9, point(26, 20, sd=0.5), {"blue": 1.0}, {"sedan": 1.0}, track=1)))  # id 1 reused far away
    assert len(wm.objects) == 2
    blue = next(o for o in wm.objects.values() if o.colors.best()[0] == "blue")
    assert blue.n == 6


@pytest.mark.parametrize("track_gate, objects", [(None, 2), (30.0, 1)])
def test_a_looser_track_gate_joins_a_far_observation_of_the_same_track_only(track_gate: float | None,
                                                                           objects: int) -> None:
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig(track_gate_chi2=track_gate))
    for k in range(1, 4):
        wm.update(frame(k, obs(k, point(20, 20, sd=0.5), RED, SUV, track=3)))
    far = point(22.5, 20, sd=0.5)  # d^2 about 18 from the object: outside the 99 % gate (11.3), inside 30
    wm.update(frame(4, obs(4, far, RED, SUV, track=3)))
    assert len(wm.objects) == objects
    wm.update(frame(5, obs(5, point(20, 17.5, sd=0.5), RED, SUV)))  # as far, no track id: never the track gate
    assert len(wm.objects) == objects + 1


# --------------------------------------------------------------------------------------- attributes

def test_ten_weak_orange_votes_and_one_strong_red_vote_combine_by_bayes() -> None:
    labels = ("red", "orange", "blue")
    C = np.array([[0.9, 0.08, 0.02], [0.08, 0.9, 0.02], [0.05, 0.05, 0.9]])
    model = ConfusionModel(labels, C)
    belief = AttributeBelief(model)
    weak_orange = {"orange": 0.4, "red": 0.35, "blue": 0.25}
    strong_red = {"red": 0.98, "orange": 0.01, "blue": 0.01}
    for _ in range(10):
        belief.update(weak_orange)
    belief.update(strong_red)
    lw, ls = C @ np.array([0.35, 0.4, 0.25]), C @ np.array([0.98, 0.01, 0.01])  # L(c) = sum_k s_k C[c, k]
    post = lw ** 10 * ls / 3
    post /= post.sum()
    np.testing.assert_allclose([belief.probs[x] for x in labels], post, rtol=1e-9)
    assert belief.best()[0] == "red" and belief.probs["red"] > 0.7  # one strong vote outweighs ten weak ones
    mean = np.mean([[0.35, 0.4, 0.25]] * 10 + [[0.98, 0.01, 0.01]], axis=0)
    assert mean[0] < 0.45  # averaging dilutes the strong vote into a hesitant score
    for _ in range(20):
        belief.update(weak_orange)
    assert belief.best()[0] == "orange"  # but thirty consistent weak votes outweigh it: evidence multiplies


def test_confusion_from_accuracy_sends_errors_to_neighbours() -> None:
    m = ConfusionModel.from_accuracy(("red", "orange", "blue"), 0.9, {"red": ("orange",)})
    assert m.matrix[0, 0] == pytest.approx(0.9) and m.matrix[0, 1] == pytest.approx(0.07)
    assert np.allclose(m.matrix.sum(axis=1), 1)
    with pytest.raises(ValueError):
        ConfusionModel(("a", "b"), np.array([[0.5, 0.4], [0.5, 0.5]]))


# --------------------------------------------------------------------------------------- belief map

def test_belief_map_equations_against_hand_computed_values() -> None:
    k = knowledge()
    cov = CoverageMap(k.half_size_m, cell_m=2.0)
    bm = BeliefMap(k, cov, p_detect=0.8, false_match=0.05)
    b0 = bm.beliefs({})
    assert b0["e1"]["a"] == pytest.approx(0.6) and b0["e1"]["b"] == pytest.approx(0.3)
    xs, ys = cov.centres()
    half_a = (xs > 0) & (xs < 20) & (ys > 0) & (ys < 40)  # the western half of AOI a
    cov.seen[half_a] = True
    f = bm.covered_fraction()
    assert f["a"] == pytest.approx(0.5) and f["b"] == 0.0
    la = 1 - 0.8 * 0.5
    b1 = bm.beliefs({})
    z = 0.6 * la + 0.3 + 0.1
    assert b1["e1"]["a"] == pytest.approx(0.6 * la / z) and b1["e1"]["b"] == pytest.approx(0.3 / z)
    b2 = bm.beliefs({"e1": {"b": 0.5}})
    lb = 0.5 + (0.8 / 0.05) * 0.5
    z = 0.6 * la + 0.3 * lb + 0.1
    assert b2["e1"]["b"] == pytest.approx(0.3 * lb / z)


def test_residual_belief_against_hand_computed_values() -> None:
    """R_e,a = (1 - P_e) prior_a (1 - f_a) / (sum_a prior_a (1 - p_d f_a) + rest)."""
    k = knowledge()
    cov = CoverageMap(k.half_size_m, cell_m=2.0)
    xs, ys = cov.centres()
    cov.seen[(xs < -20) & (xs > -40) & (ys < -1) & (ys > -40)] = True  # the western half of AOI b
    bm = BeliefMap(k, cov, p_detect=0.8, false_match=0.05)
    fb = bm.covered_fraction()["b"]
    assert fb == pytest.approx(0.5, abs=0.03) and bm.covered_fraction()["a"] == 0.0
    r = bm.residual({"e1": 0.8})["e1"]
    z = 0.6 + 0.3 * (1 - 0.8 * fb) + 0.1
    assert r["a"] == pytest.approx(0.2 * 0.6 / z) and r["b"] == pytest.approx(0.2 * 0.3 * (1 - fb) / z)
    assert bm.residual({"e1": 1.0})["e1"] == {"a": 0.0, "b": 0.0}  # a report that is surely right leaves nothing


@given(st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=1, max_size=5), st.floats(0, 1))
def test_residual_belief_is_a_share_of_the_chance_the_report_is_wrong(aois, p) -> None:
    """Each R_e,a >= 0, and their sum is at most 1 - P_e (the rest: outside every AOI, or seen and missed)."""
    from types import SimpleNamespace

    from worldmodel.belief import residual_belief

    total = max(sum(prior for prior, _ in aois), 1.0)
    areas = [SimpleNamespace(id=f"a{i}", priors={"e": prior / total}) for i, (prior, _) in enumerate(aois)]
    covered = {f"a{i}": f for i, (_, f) in enumerate(aois)}
    r = residual_belief(areas, covered, {"e": p})["e"]
    assert set(r) == set(covered) and all(v >= 0 for v in r.values())
    assert sum(r.values()) <= (1 - p) + 1e-9


def test_coverage_marks_the_ground_the_camera_sees(real_frame) -> None:
    cov = CoverageMap(250.0)
    cells = cov.update(real_frame)
    assert len(cells) > 50 and cov.seen.sum() == len(cells)
    xs, ys = cov.centres()
    seen_xy = np.stack([xs[cov.seen], ys[cov.seen]], axis=1)
    cam = real_frame.camera.position[:2]
    assert np.linalg.norm(seen_xy - cam, axis=1).max() <= 60 + 2


# -------------------------------------------------------------------------------------------- rules

def test_rule_drop_infeasible_points_removes_ground_and_wall_points_and_recentres() -> None:
    rng = np.random.default_rng(2)
    car = np.column_stack([rng.uniform(19, 21, 60), rng.uniform(19, 23, 60), rng.uniform(0.5, 1.5, 60)])
    ground = np.column_stack([rng.uniform(14, 16, 40), rng.uniform(19, 23, 40), np.full(40, 0.02)])
    p = point(17.5, 21.0, samples=np.vstack([car, ground]))
    r = drop_infeasible_points(p, knowledge())
    assert r.action == "refine" and "dropped 40 of 100" in r.reason
    assert math.dist(r.point.xyz[:2], (20.0, 21.0)) < 0.4 and len(r.point.samples) == 60
    assert drop_infeasible_points(point(20, 20, samples=car), knowledge()).action == "keep"
    assert drop_infeasible_points(point(20, 20), knowledge()).action == "keep"  # nothing to refine


@pytest.mark.parametrize("rule, bad, good", [
    (car_on_the_ground, point(20, 20, z=5.0), point(20, 20, z=0.9)),
    (car_on_the_ground, point(20, 20, z=-2.0), point(20, 20, z=0.2)),
    (not_inside_a_structure, point(55, 55), point(45, 55)),
    (not_inside_static_voxels, point(-19.5, 20.5), point(-17.5, 20.5)),
    (inside_the_world, point(150, 0), point(90, 0)),
])
def test_each_rule_discards_what_is_impossible_and_keeps_the_rest(rule, bad, good) -> None:
    k = knowledge()
    assert rule(bad, k).action == "discard" and rule(bad, k).reason
    assert rule(good, k).action == "keep"


def test_apply_rules_traces_every_rule_and_stops_at_a_discard() -> None:
    kept, trace = apply_rules(point(20, 20), knowledge())
    assert kept is not None and [t.action for t in trace] == ["keep"] * 5
    gone, trace = apply_rules(point(55, 55), knowledge())
    assert gone is None and trace[-1].rule == "not_inside_a_structure" and trace[-1].action == "discard"


def test_the_world_model_drops_observations_the_rules_discard() -> None:
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig(mode="reasoning"))
    wm.update(frame(1, obs(1, point(55, 55), RED, SUV)))  # on a roof
    assert not wm.objects and wm.trace[-1]["rules"][-1][:2] == ("not_inside_a_structure", "discard")
    none = WorldModel(scenario().mission, knowledge(), WorldModelConfig(mode="none"))
    none.update(frame(1, obs(1, point(55, 55), RED, SUV)))
    assert len(none.objects) == 1  # no world model: nothing is checked


# ----------------------------------------------------------------------------------- matching, reports

def test_match_is_attributes_times_inside_an_allowed_aoi() -> None:
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig(mode="naive"))
    wm.update(frame(1, obs(1, point(20, 20, sd=0.5), {"red": 1.0}, {"suv": 1.0})))
    [o] = wm.objects.values()
    p, terms = wm.match(o, "e1")
    assert terms["p_attributes"] == pytest.approx(1.0) and terms["p_inside"] == pytest.approx(1.0) and p == pytest.approx(1.0)
    wm.update(frame(2, obs(2, point(70, 20, sd=0.5), {"red": 1.0}, {"suv": 1.0}, box=(50, 1, 60, 9))))
    far = next(x for x in wm.objects.values() if x.position[0] > 60)
    assert wm.match(far, "e1")[1]["p_inside"] < 1e-6  # 30 m outside every AOI the EOI may be in


def test_online_report_needs_evidence_updates_on_a_better_candidate_and_explains_itself() -> None:
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig(report_threshold=0.5))
    weak = {"red": 0.6, "orange": 0.3, "blue": 0.1}
    assert wm.update(frame(1, obs(1, point(18, 21), weak, SUV, track=1))) == []  # one observation is not enough
    first = wm.update(frame(2, obs(2, point(18, 21), weak, SUV, track=1)))
    assert [r.kind for r in first] == ["online"] and first[0].object_id == 1
    for k in (3, 4):
        out = wm.update(frame(k, obs(k, point(30, 30), {"red": 0.99, "orange": 0.01}, {"suv": 0.99, "sedan": 0.01},
                                     track=2, box=(50, 10, 70, 30))))
    assert [r.kind for r in out] == ["update"] and out[0].object_id == 2 and out[0].probability > first[0].probability
    assert len(wm.online) == 2
    [offline] = wm.offline_reports()
    assert offline.kind == "offline" and offline.object_id == 2
    text = offline.explain()
    assert "P(match)" in text and "frames: 3, 4" in text and "track ids: 2" in text and "color_red & type_suv" in text
    scored = mission.score_reports(scenario(), [r.to_eoi_report() for r in wm.online])
    assert scored.n_reports == 2 and scored.n_correct_reports == 1  # the first was right (2 m off), the update wrong (14 m)


# ------------------------------------------------------------------------------ withdrawal, stopping

BLACK = {"black": 0.95, "gray": 0.05}
SEDAN = {"sedan": 0.95, "suv": 0.05}


def test_a_report_the_model_stops_believing_is_withdrawn_and_the_eoi_is_searched_for_again() -> None:
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig(report_threshold=0.7, withdraw_threshold=0.3))
    wm.update(frame(1, obs(1, point(20, 20), RED, SUV, track=1)))
    [made] = wm.update(frame(2, obs(2, point(20, 20), RED, SUV, track=1)))
    assert made.kind == "online" and set(wm.standing) == {"e1"}
    out: list = []
    k = 3
    while not out:  # the same car, now clearly a black sedan
        out = wm.update(frame(k, obs(k, point(20, 20), BLACK, SEDAN, track=1)))
        k += 1
        assert k < 10, "never withdrawn"
    [w] = out
    assert w.kind == "withdrawn" and w.object_id == made.object_id and w.probability < 0.3
    assert (w.x, w.y) == (made.x, made.y) and w.evidence["withdraws"]["t"] == made.t
    assert wm.standing == {} and wm.withdrawn == [w] and wm.online == [made]  # the report made still counts
    assert "withdraws the online report of t=1.0 s" in w.explain()
    assert not wm.confident()
    # another car, a red SUV, is reported afresh
    wm.update(frame(20, obs(20, point(30, 30), RED, SUV, track=2, box=(50, 10, 70, 30))))
    [again] = wm.update(frame(21, obs(21, point(30, 30), RED, SUV, track=2, box=(50, 10, 70, 30))))
    assert again.kind == "online" and again.object_id != made.object_id and wm.standing["e1"] == again


def test_the_mission_is_confident_only_after_the_report_held_for_confident_s() -> None:
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig(report_threshold=0.7, confident_s=2.0,
                                                                      stop_gain=None))
    wm.update(frame(1, obs(1, point(20, 20), RED, SUV)))
    assert wm.update(frame(2, obs(2, point(20, 20), RED, SUV))) and not wm.confident()  # reported at t=1.0
    for k in range(3, 8):  # t = 1.5 .. 3.5: no new evidence, the belief holds
        wm.update(frame(k))
        assert wm.confident() == (0.5 * k - 1.0 >= 2.0)
    assert wm.confident()
    instant = WorldModel(scenario().mission, knowledge(), WorldModelConfig(report_threshold=0.7, confident_s=0.0,
                                                                           stop_gain=None))
    instant.update(frame(1, obs(1, point(20, 20), RED, SUV)))
    instant.update(frame(2, obs(2, point(20, 20), RED, SUV)))
    assert instant.confident()  # 0 s: the old rule, every EOI has a report


def test_doubt_below_the_report_threshold_restarts_the_confidence_clock() -> None:
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig(report_threshold=0.7, withdraw_threshold=0.05,
                                                                      confident_s=1.0))
    wm.update(frame(1, obs(1, point(20, 20), RED, SUV, track=1)))
    wm.update(frame(2, obs(2, point(20, 20), RED, SUV, track=1)))
    for k in (3, 4):
        wm.update(frame(k, obs(k, point(20, 20), RED, SEDAN, track=1)))
    [o] = wm.objects.values()
    p = wm.match(o, "e1")[0]
    assert 0.05 <= p < 0.7 and set(wm.standing) == {"e1"}
    for k in range(5, 10):  # the doubt stays, so the clock never runs
        wm.update(frame(k))
        assert not wm.confident()


def test_a_report_below_the_settle_threshold_stands_but_does_not_count_as_found() -> None:
    config = WorldModelConfig(report_threshold=0.7, settle_threshold=0.95, confident_s=0.0, stop_gain=None)
    wm = WorldModel(scenario().mission, knowledge(), config)
    wm.update(frame(1, obs(1, point(20, 20), RED, SUV)))
    [made] = wm.update(frame(2, obs(2, point(20, 20), RED, SUV)))
    [o] = wm.objects.values()
    assert 0.7 <= wm.match(o, "e1")[0] < 0.95 and wm.standing == {"e1": made}
    assert wm.settled == {} and not wm.confident()  # reported, yet the search and the mission go on
    k = 3
    while wm.match(o, "e1")[0] < 0.95:  # more looks at the same red SUV raise the belief past the settle threshold
        wm.update(frame(k, obs(k, point(20, 20), RED, SUV)))
        k += 1
        assert k < 40
    assert set(wm.settled) == {"e1"} and wm.confident()
    plain = WorldModel(scenario().mission, knowledge(), WorldModelConfig(report_threshold=0.7, confident_s=0.0,
                                                                         stop_gain=None))
    plain.update(frame(1, obs(1, point(20, 20), RED, SUV)))
    plain.update(frame(2, obs(2, point(20, 20), RED, SUV)))
    assert plain.settled == plain.standing and plain.confident()  # unset: every standing report counts
    with pytest.raises(ValueError, match="settle_threshold"):
        WorldModelConfig(report_threshold=0.8, settle_threshold=0.75)


def test_with_stop_gain_the_mission_searches_on_while_the_report_may_be_wrong() -> None:
    """A report at P 0.7-0.9 leaves (1 - P) of the EOI for the unseen ground of AOIs a and b: the mission goes on
    (unless the planner has nothing left to fly) until more looks make the report surer than `stop_gain` allows."""
    config = WorldModelConfig(report_threshold=0.7, confident_s=0.0, stop_gain=0.02)
    wm = WorldModel(scenario().mission, knowledge(), config)
    wm.update(frame(1, obs(1, point(20, 20), RED, SUV)))
    [made] = wm.update(frame(2, obs(2, point(20, 20), RED, SUV)))
    [o] = wm.objects.values()
    p = wm.match(o, "e1")[0]
    residual = wm.residual()
    assert residual is not None and set(residual) == {"e1"}
    assert residual["e1"] == pytest.approx({"a": (1 - p) * 0.6, "b": (1 - p) * 0.3})  # nothing seen yet
    assert wm.standing == {"e1": made} and not wm.confident() and wm.confident(idle=True)
    k = 3
    while not wm.confident():  # more looks at the red SUV: P(match) rises, the chance it is elsewhere falls
        wm.update(frame(k, obs(k, point(20, 20), RED, SUV)))
        k += 1
        assert k < 60
    assert (1 - wm.match(o, "e1")[0]) * 0.9 < 0.02
    plain = WorldModel(scenario().mission, knowledge(), WorldModelConfig(report_threshold=0.7, confident_s=0.0,
                                                                         stop_gain=None))
    plain.update(frame(1, obs(1, point(20, 20), RED, SUV)))
    plain.update(frame(2, obs(2, point(20, 20), RED, SUV)))
    assert plain.residual() is None and plain.confident()  # None: a report ends the search for its EOI


@pytest.mark.parametrize("mode", ["none", "reasoning"])
def test_modes_without_accumulation_never_withdraw(mode: str) -> None:
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig(mode=mode))
    wm.update(frame(1, obs(1, point(20, 20), {"red": 1.0}, {"suv": 1.0})))
    assert set(wm.standing) == {"e1"}
    for k in (2, 3, 4):
        assert all(r.kind != "withdrawn" for r in wm.update(frame(k, obs(k, point(20, 20), BLACK, SEDAN))))
    assert wm.withdrawn == [] and set(wm.standing) == {"e1"}


def test_a_withdrawal_threshold_above_the_report_threshold_is_refused() -> None:
    with pytest.raises(ValueError, match="withdraw_threshold"):
        WorldModelConfig(report_threshold=0.6, withdraw_threshold=0.7)


def test_the_report_file_lists_withdrawals_beside_the_reports_made() -> None:
    from worldmodel.reports import reports_document
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig(report_threshold=0.7, withdraw_threshold=0.3))
    for k in (1, 2):
        wm.update(frame(k, obs(k, point(20, 20), RED, SUV, track=1)))
    for k in range(3, 10):
        wm.update(frame(k, obs(k, point(20, 20), BLACK, SEDAN, track=1)))
    doc = reports_document(wm.online, wm.offline_reports(), None, wm.withdrawn)
    assert [r["kind"] for r in doc["online"]] == ["online"] and [r["kind"] for r in doc["withdrawn"]] == ["withdrawn"]
    assert doc["withdrawn"][0]["evidence"]["withdraws"]["kind"] == "online"


def test_explain_prints_the_withdrawals_between_the_online_and_offline_reports(tmp_path, capsys) -> None:
    import json

    from neusis.cli import main
    from worldmodel.reports import reports_document
    wm = WorldModel(scenario().mission, knowledge(), WorldModelConfig(report_threshold=0.7, withdraw_threshold=0.3))
    for k in (1, 2):
        wm.update(frame(k, obs(k, point(20, 20), RED, SUV, track=1)))
    for k in range(3, 10):
        wm.update(frame(k, obs(k, point(20, 20), BLACK, SEDAN, track=1)))
    (tmp_path / "report.json").write_text(json.dumps(reports_document(wm.online, wm.offline_reports(), None,
                                                                      wm.withdrawn), default=float))
    assert main(["explain", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert text.index("== online reports (1)") < text.index("== withdrawals (1)") < text.index("== offline reports")
    assert "withdrawn report for e1" in text and "withdraws the online report of t=1.0 s" in text
