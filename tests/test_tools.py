"""The tool API: registry, toolkit binding, projection, oracle, classical and zero-shot backends."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

import mission
from mission.frame import CameraPose
from sim import BuiltinSimulator, SimConfig
from tools.backends.projection import project_bbox_center_backend, project_pointcloud_backend
from tools.registry import Registry, RegistryError, backend, tool
from tools.toolkit import ToolConfig, Toolkit, ToolResources
from tools.types import Detection, Mask, Point3D, ScoredLabels

from neusis.agent import truth_resources
from tests.scenes import bare_scenario

UNTRAINED = ToolConfig(backends={"find": "classical", "segment": "classical", "classify_object_attributes": "zeroshot",
                                 "classify_object_types": "zeroshot"})
API = ["classify_object_attributes", "classify_object_types", "crop", "find", "project_to_3d", "segment", "track"]


def simulator_for(scenario: mission.Scenario, **cfg) -> tuple[BuiltinSimulator, ToolResources]:
    sim = BuiltinSimulator(SimConfig(segmentation=True, **cfg))
    sim.reset(scenario)
    return sim, truth_resources(sim)


@pytest.fixture(scope="module")
def one_car():
    scenario = bare_scenario([{"id": "red1", "type": "suv", "color": "red", "x": 10.0, "y": 0.0, "yaw": 0.3}])
    sim, res = simulator_for(scenario)
    frame = sim.render(CameraPose.from_angles(-2.0, 0.0, 16.0, 0.0, -math.atan2(16.0, 12.0)))
    yield sim, res, frame
    sim.close()


# ------------------------------------------------------------------------------------------------ registry

def test_registry_finds_every_api_tool_with_its_contract() -> None:
    reg = Registry.discover()
    assert sorted(reg.tools) == API
    text = reg.api_description()
    assert "def find(frame: Frame, object_name: str) -> list[Detection]:" in text
    assert "def project_to_3d(frame: Frame, target: Mask | Detection, method: str | None = None) -> Point3D:" in text
    for name in API:
        assert reg.tools[name].doc.split()[0] in text
    assert reg.api_hash() == Registry.discover().api_hash()


def test_a_new_tool_is_one_file_and_appears_in_the_api(tmp_path, monkeypatch) -> None:
    (tmp_path / "my_tools.py").write_text(textwrap.dedent('''
        from mission.frame import Frame
        from tools.registry import tool

        @tool
        def mean_brightness(frame: Frame) -> float:
            """Mean brightness of the frame, 0-255."""
            return float(frame.rgb.mean())
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    base = Registry.discover()
    reg = Registry.discover(extra=["my_tools"])
    assert "def mean_brightness(frame: Frame) -> float:" in reg.api_description()
    assert reg.api_hash() != base.api_hash()
    kit = Toolkit(ToolConfig(modules=["my_tools"]))
    frame = mission.Frame(0, 0.0, np.full((8, 8, 3), 100, np.uint8), np.ones((8, 8), np.float32),
                          mission.Pose(0, 0, 10, 0), CameraPose.from_angles(0, 0, 10, 0, -1.0),
                          mission.CameraIntrinsics.from_fov(8, 8))
    assert kit.mean_brightness(frame) == 100.0
    assert "mean_brightness" in kit.namespace()


def test_decorators_insist_on_docstrings_and_type_hints() -> None:
    with pytest.raises(RegistryError, match="docstring"):
        @tool
        def no_doc(x: int) -> int:
            return x
    with pytest.raises(RegistryError, match="type hints"):
        @tool
        def no_hints(x) -> int:  # type: ignore[no-untyped-def]
            """Doc."""
            return x
    with pytest.raises(RegistryError, match="docstring"):
        @backend("find", "nodoc")
        def nodoc(frame, object_name):  # type: ignore[no-untyped-def]
            return []


def test_toolkit_rejects_unknown_tools_backends_and_options() -> None:
    with pytest.raises(RegistryError, match="unknown tool"):
        Toolkit(ToolConfig(backends={"fly": "fast"}))
    with pytest.raises(RegistryError, match="no backend 'magic'.*available"):
        Toolkit(ToolConfig(backends={"find": "magic"}))
    with pytest.raises(ValueError):
        Toolkit(ToolConfig(options={"find/classical": {"min_pixels": "many"}}))
    with pytest.raises(RegistryError, match="takes no options"):
        Toolkit(ToolConfig(options={"project_to_3d/pointcloud": {"x": 1}}))
    with pytest.raises(RegistryError, match="unknown backend 'find/yolo'"):
        Toolkit(ToolConfig(options={"find/yolo": {}}))


def test_toolkit_checks_backend_signatures(tmp_path, monkeypatch) -> None:
    (tmp_path / "bad_backend.py").write_text(textwrap.dedent('''
        from tools.registry import backend

        @backend("find", "wrong")
        def wrong(image, name):
            """Takes the wrong arguments."""
            return []
    '''))
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(RegistryError, match="takes \\(image, name\\)"):
        Toolkit(ToolConfig(backends={"find": "wrong"}, modules=["bad_backend"]))


# ------------------------------------------------------------------------------------------------ types

def test_value_types_validate() -> None:
    with pytest.raises(ValueError):
        Detection((10, 10, 5, 20), 0.5, "car")
    with pytest.raises(ValueError):
        Detection((0, 0, 5, 5), 1.5, "car")
    with pytest.raises(ValueError):
        ScoredLabels({"red": 0.5, "blue": 0.6})
    with pytest.raises(ValueError):
        Point3D(np.zeros(3), -np.eye(3))
    s = ScoredLabels.from_scores(["a", "b"], [0.0, math.log(3.0)])
    assert s["b"] == pytest.approx(0.75) and s.best() == ("b", pytest.approx(0.75))


# ------------------------------------------------------------------------------------------------ projection

def _car_mask(sim, frame, name: str) -> Mask:
    oid = next(i for i, n in sim.object_names().items() if n == name)
    return Mask(frame.seg == oid)


def test_pointcloud_projection_lands_on_the_car(one_car) -> None:
    sim, _, frame = one_car
    car = sim.world.car("red1")
    p = project_pointcloud_backend(frame, _car_mask(sim, frame, "red1"))
    assert math.dist(p.xyz[:2], (car.x, car.y)) < 1.0
    assert 0.3 < p.z < car.dimensions[2]
    assert p.n_points > 50


def test_pointcloud_rejects_background_leaking_into_the_mask(one_car) -> None:
    sim, _, frame = one_car
    car = sim.world.car("red1")
    mask = _car_mask(sim, frame, "red1")
    v, u = np.nonzero(mask.pixels)
    leaky = np.zeros_like(mask.pixels)
    pad = 6  # the whole box and more: lots of ground behind and around the car
    leaky[max(v.min() - pad, 0):v.max() + pad, max(u.min() - pad, 0):u.max() + pad] = True
    robust = project_pointcloud_backend(frame, Mask(leaky))
    assert robust.extras["rejected"] > 0
    assert math.dist(robust.xyz[:2], (car.x, car.y)) < 1.5


def test_bbox_center_projection_is_the_baseline(one_car) -> None:
    sim, _, frame = one_car
    car = sim.world.car("red1")
    box = _car_mask(sim, frame, "red1").box
    p = project_bbox_center_backend(frame, Detection(box, 1.0, "car"))
    assert p.method == "bbox_center" and p.n_points == 1
    assert math.dist(p.xyz[:2], (car.x, car.y)) < 3.0
    # the method argument overrides the configured one
    q = project_pointcloud_backend(frame, Detection(box, 1.0, "car"), method="bbox_center")
    assert np.allclose(p.xyz, q.xyz)
    with pytest.raises(ValueError, match="unknown method"):
        project_pointcloud_backend(frame, Detection(box, 1.0, "car"), method="magic")


def test_covariance_grows_with_range() -> None:
    scenario = bare_scenario([{"id": "c", "type": "sedan", "color": "blue", "x": 0.0, "y": 0.0}])
    sim, _ = simulator_for(scenario)
    sizes = []
    for back in (10.0, 40.0):
        frame = sim.render(CameraPose.from_angles(-back, 0.0, 20.0, 0.0, -math.atan2(20.0, back)))
        p = project_pointcloud_backend(frame, _car_mask(sim, frame, "c"))
        sizes.append(float(np.trace(p.cov)))
    sim.close()
    assert sizes[1] > sizes[0]


# ------------------------------------------------------------------------------------------------ backends

def test_oracle_backends_report_truth_within_the_radius(one_car) -> None:
    sim, res, frame = one_car
    near = Toolkit(ToolConfig(backends={t: "oracle" for t in ("find", "segment", "classify_object_attributes",
                                                               "classify_object_types")}), res)
    dets = near.find(frame, "car")
    assert len(dets) == 1
    assert near.classify_object_attributes(frame, dets[0], ["red", "orange", "blue"]).best()[0] == "red"
    assert near.classify_object_types(frame, dets[0], ["sedan", "suv"]).best()[0] == "suv"
    assert near.segment(frame, dets[0]).area == int((frame.seg == next(
        i for i, n in sim.object_names().items() if n == "red1")).sum())
    far = Toolkit(ToolConfig(backends={"find": "oracle"}, options={"find/oracle": {"report_radius_m": 5.0}}), res)
    assert far.find(frame, "car") == []
    assert near.find(frame, "house") == []


def test_oracle_needs_segmentation_and_objects(one_car) -> None:
    _, res, frame = one_car
    with pytest.raises(ValueError, match="ToolResources.objects"):
        Toolkit(ToolConfig(backends={"find": "oracle"}))
    kit = Toolkit(ToolConfig(backends={"find": "oracle"}), res)
    no_seg = mission.Frame(frame.index, frame.t, frame.rgb, frame.depth, frame.pose, frame.camera, frame.intrinsics)
    with pytest.raises(ValueError, match="segmentation=True"):
        kit.find(no_seg, "car")


def test_classical_detector_finds_the_lone_car(one_car) -> None:
    sim, res, frame = one_car
    kit = Toolkit(UNTRAINED, res)
    dets = kit.find(frame, "car")
    truth = _car_mask(sim, frame, "red1").box
    assert len(dets) == 1 and Detection(truth, 1.0, "car").iou(dets[0]) > 0.6
    mask = kit.segment(frame, dets[0])
    assert mask.area > 0.6 * _car_mask(sim, frame, "red1").area


@pytest.mark.parametrize("color", mission.CAR_COLORS)
def test_zero_shot_colour_on_a_clear_day(color: str) -> None:
    scenario = bare_scenario([{"id": "c", "type": "sedan", "color": color, "x": 0.0, "y": 0.0}])
    sim, res = simulator_for(scenario, sensor_noise=False)
    frame = sim.render(CameraPose.from_angles(-12.0, 0.0, 18.0, 0.0, -math.atan2(18.0, 12.0)))
    box = _car_mask(sim, frame, "c").box
    sim.close()
    kit = Toolkit(UNTRAINED, res)
    scores = kit.classify_object_attributes(frame, Detection(box, 1.0, "car"), list(mission.CAR_COLORS))
    assert sum(scores.values()) == pytest.approx(1.0)
    if color not in ("black", "silver"):  # dark and grey paint lose votes to asphalt, glass and concrete
        assert scores.best()[0] == color


@pytest.mark.parametrize("car_type", ["sedan", "suv"])
def test_zero_shot_type_from_height(car_type: str) -> None:
    scenario = bare_scenario([{"id": "c", "type": car_type, "color": "blue", "x": 0.0, "y": 0.0}])
    sim, res = simulator_for(scenario)
    frame = sim.render(CameraPose.from_angles(-12.0, 0.0, 18.0, 0.0, -math.atan2(18.0, 12.0)))
    box = _car_mask(sim, frame, "c").box
    sim.close()
    scores = Toolkit(UNTRAINED, res).classify_object_types(frame, Detection(box, 1.0, "car"), ["sedan", "suv"])
    assert scores.best()[0] == car_type


def test_crop_is_the_enlarged_box(one_car) -> None:
    _, res, frame = one_car
    kit = Toolkit(UNTRAINED, res)
    patch = kit.crop(frame, Detection((10.0, 20.0, 30.0, 30.0), 1.0, "car"), margin=0.0)
    assert patch.shape == (10, 20, 3)
    assert np.array_equal(patch, frame.rgb[20:30, 10:30])


def test_the_oracle_radius_is_measured_on_the_ground_or_in_depth(one_car) -> None:
    """The car is 12 m from the camera on the ground and 20 m away along the optical axis."""
    _, res, frame = one_car

    def found(measure: str, radius: float) -> int:
        kit = Toolkit(ToolConfig(backends={"find": "oracle"},
                                 options={"find/oracle": {"report_radius_m": radius, "measure": measure}}), res)
        return len(kit.find(frame, "car"))

    assert (found("ground", 15.0), found("depth", 15.0), found("depth", 25.0), found("ground", 8.0)) == (1, 0, 1, 0)
