"""The built-in renderer through the public simulator interface: planar depth, segmentation, colour,
sky, determinism, weather and the Frame type's validation.

Conventions (design guide): ENU metres; depth is planar (along the optical axis), +inf for sky; camera
axes x right, y down, z forward; pixel (u, v) has its centre at (u + 0.5, v + 0.5).
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from typing import Any

import numpy as np
import pytest

import mission
from mission.vocabulary import PAINT_RGB
from sim import BuiltinSimulator, SimConfig

# Small, fast configurations: exact (no sensor noise) and noisy; both fill the segmentation image.
EXACT = SimConfig(width=64, height=48, sensor_noise=False, segmentation=True, shadow_resolution_m=1.0)
NOISY = SimConfig(width=64, height=48, sensor_noise=True, segmentation=True, shadow_resolution_m=1.0)
TOP_VIEW = SimConfig(width=160, height=120, sensor_noise=False, segmentation=True, shadow_resolution_m=1.0)


def scenario(cars: list[dict[str, Any]] | None = None, *, generate: bool = False, seed: int = 7,
             size_m: float = 200.0, weather: str = "clear", time_of_day: str = "day") -> mission.Scenario:
    return mission.parse_scenario({
        "format": "neusis-scenario/1",
        "mission": {
            "start": {"x": 0.0, "y": 0.0, "z": 20.0, "yaw": 0.0},
            "eois": [{"id": "eoi1", "description": "a red SUV"}],
            "aois": [{"id": "aoi1", "polygon": [[-40.0, -40.0], [40.0, -40.0], [40.0, 40.0], [-40.0, 40.0]]}],
        },
        "world": {"seed": seed, "size_m": size_m, "weather": weather, "time_of_day": time_of_day,
                  "generate": generate, "cars": cars or []},
    })


def car(car_id: str, car_type: str, color: str, x: float, y: float, yaw: float = 0.0) -> dict[str, Any]:
    return {"id": car_id, "type": car_type, "color": color, "x": x, "y": y, "yaw": yaw}


def object_id(sim: BuiltinSimulator, name: str) -> int:
    ids = [i for i, n in sim.object_names().items() if n == name]
    assert len(ids) == 1, f"expected exactly one object named {name!r}, got {ids}"
    return ids[0]


def normalised_rays(intr: mission.CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(x/z, y/z) of every pixel centre's ray in camera coordinates, H x W each."""
    u, v = np.meshgrid(np.arange(intr.width) + 0.5, np.arange(intr.height) + 0.5)
    return (u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy


def back_project(frame: mission.Frame) -> np.ndarray:
    """ENU points (H x W x 3) of every pixel from its planar depth, intrinsics and camera pose (NaN: sky)."""
    xn, yn = normalised_rays(frame.intrinsics)
    d = frame.depth.astype(np.float64)
    d = np.where(np.isfinite(d), d, np.nan)  # sky: no point
    cam = np.stack([xn * d, yn * d, d], axis=-1)
    return cam @ frame.camera.rotation.T + frame.camera.position


@pytest.fixture(scope="module")
def bare() -> BuiltinSimulator:
    sim = BuiltinSimulator(EXACT)
    sim.reset(scenario())
    yield sim
    sim.close()


# ------------------------------------------------------------------------------------------------ depth

@pytest.mark.parametrize("h", [3.0, 20.0, 57.25])
def test_depth_straight_down_on_bare_ground_equals_height(bare: BuiltinSimulator, h: float) -> None:
    frame = bare.render(mission.CameraPose.from_angles(4.0, -3.0, h, 0.8, -math.pi / 2))
    assert frame.depth.shape == (48, 64) and frame.depth.dtype == np.float32
    np.testing.assert_allclose(frame.depth, h, atol=1e-3, rtol=0)


def test_depth_straight_down_with_noise_is_within_the_depth_noise() -> None:
    sim = BuiltinSimulator(NOISY)
    try:
        sim.reset(scenario())
        h = 25.0
        frame = sim.render(mission.CameraPose.from_angles(0.0, 0.0, h, 0.0, -math.pi / 2))
        rel = frame.depth.astype(np.float64) / h - 1.0
        sigma = sim.conditions.depth_noise_rel
        assert sigma > 0
        assert np.all(np.abs(rel) < 6 * sigma), f"depth off by up to {np.abs(rel).max():.4f} (sigma {sigma})"
        assert abs(rel.mean()) < 0.5 * sigma  # unbiased
        assert 0.5 * sigma < rel.std() < 1.5 * sigma  # noise is present and of the documented size
    finally:
        sim.close()


@pytest.mark.parametrize("yaw", [0.0, 2.3])
def test_depth_at_pitch_minus_45_matches_ray_plane_intersection(bare: BuiltinSimulator, yaw: float) -> None:
    h, pitch = 10.0, -math.pi / 4
    frame = bare.render(mission.CameraPose.from_angles(-6.0, 9.0, h, yaw, pitch))
    intr = frame.intrinsics
    # Angle of each pixel row's ray below the optical axis (positive: below), then its depression below the
    # horizon; the slant range to the ground along the ray is h / sin(depression) and its planar depth is
    # that times cos(angle to axis) -- the same for every pixel of a row.
    v = np.arange(intr.height) + 0.5
    below_axis = np.arctan((v - intr.cy) / intr.fy)
    depression = -pitch + below_axis
    assert np.all(depression > 0.05), "test set-up: every row should see the ground"
    expected_row = h / np.sin(depression) * np.cos(below_axis)
    np.testing.assert_allclose(frame.depth, np.broadcast_to(expected_row[:, None], frame.depth.shape),
                               rtol=1e-4, atol=1e-3)
    # planar, not Euclidean: constant along each row
    assert np.all(frame.depth.max(axis=1) - frame.depth.min(axis=1) < 1e-3)


def test_back_projected_ground_pixels_lie_on_the_ground_plane(bare: BuiltinSimulator) -> None:
    frame = bare.render(mission.CameraPose.from_angles(12.0, -7.0, 15.0, 2.0, -0.6))
    ground = np.isfinite(frame.depth)
    assert ground.sum() > 0.8 * ground.size  # a few top rows are sky
    pts = back_project(frame)[ground]
    depth = frame.depth[ground].astype(np.float64)
    assert np.all(np.abs(pts[:, 2]) < 1e-3 + 1e-5 * depth), f"max |z| {np.abs(pts[:, 2]).max():.2e}"
    assert set(np.unique(frame.seg[ground])) == {object_id(bare, "ground")}


# ------------------------------------------------------------------------------------------------ cars

CAR_HEIGHT = {t: mission.CAR_DIMENSIONS[t][2] for t in mission.CAR_TYPES}


@pytest.fixture(scope="module")
def two_cars() -> tuple[BuiltinSimulator, mission.Frame]:
    """A red sedan west and a blue SUV east of the origin, seen from 10 m straight above."""
    sim = BuiltinSimulator(TOP_VIEW)
    sim.reset(scenario([car("sedan1", "sedan", "red", -2.5, 0.0, math.pi / 2),
                        car("suv1", "suv", "blue", 2.5, 0.0, math.pi / 2)]))
    frame = sim.render(mission.CameraPose.from_angles(0.0, 0.0, 10.0, math.pi / 2, -math.pi / 2))
    yield sim, frame
    sim.close()


def test_cars_appear_in_segmentation_under_their_scenario_ids(two_cars) -> None:
    sim, frame = two_cars
    names = sim.object_names()
    assert "sedan1" in names.values() and "suv1" in names.values()
    for name in ("sedan1", "suv1"):
        n = int((frame.seg == object_id(sim, name)).sum())
        assert n > 300, f"{name}: only {n} pixels"
    assert set(np.unique(frame.seg)) == {object_id(sim, "ground"), object_id(sim, "sedan1"),
                                         object_id(sim, "suv1")}


def test_car_pixels_have_depth_of_camera_height_minus_car_height(two_cars) -> None:
    sim, frame = two_cars
    tops = {}
    for name, car_type in (("sedan1", "sedan"), ("suv1", "suv")):
        d = frame.depth[frame.seg == object_id(sim, name)]
        tops[car_type] = float(d.min())
        assert tops[car_type] == pytest.approx(10.0 - CAR_HEIGHT[car_type], abs=0.02)
        assert d.max() <= 10.0 + 1e-3  # nothing of the car below the ground
    assert tops["sedan"] - tops["suv"] == pytest.approx(0.4, abs=0.03)


def test_camera_axes_car_east_of_a_north_looking_camera_is_on_the_right(two_cars) -> None:
    """Camera looking north (yaw pi/2) and tilted straight down: +x (east) is image right, +y is image top."""
    sim, frame = two_cars
    _, u_suv = np.nonzero(frame.seg == object_id(sim, "suv1"))     # at x = +2.5
    _, u_sedan = np.nonzero(frame.seg == object_id(sim, "sedan1"))  # at x = -2.5
    assert u_suv.min() > frame.intrinsics.cx > u_sedan.max()


def test_back_projected_car_pixels_lie_in_the_car_box(two_cars) -> None:
    sim, frame = two_cars
    pts = back_project(frame)
    for name, x, car_type in (("sedan1", -2.5, "sedan"), ("suv1", 2.5, "suv")):
        p = pts[frame.seg == object_id(sim, name)]
        length, width, height = mission.CAR_DIMENSIONS[car_type]
        # yaw pi/2: length along y, width along x
        assert np.all(np.abs(p[:, 0] - x) <= width / 2 + 1e-3)
        assert np.all(np.abs(p[:, 1]) <= length / 2 + 1e-3)
        assert np.all((p[:, 2] > 0.0) & (p[:, 2] <= height + 1e-3))


@pytest.mark.parametrize("color", mission.CAR_COLORS)
def test_car_roof_colour_is_closest_to_its_paint_in_clear_day(color: str) -> None:
    sim = BuiltinSimulator(TOP_VIEW)
    try:
        sim.reset(scenario([car("sedan1", "sedan", color, -2.5, 0.0, math.pi / 2),
                            car("suv1", "suv", color, 2.5, 0.0, math.pi / 2)]))
        frame = sim.render(mission.CameraPose.from_angles(0.0, 0.0, 10.0, 0.0, -math.pi / 2))
        for name in ("sedan1", "suv1"):
            mask = frame.seg == object_id(sim, name)
            top = mask & (frame.depth <= frame.depth[mask].min() + 0.05)
            assert top.sum() >= 50
            mean = frame.rgb[top].astype(np.float64).mean(axis=0)
            dist = {c: float(np.linalg.norm(mean - np.array(rgb))) for c, rgb in PAINT_RGB.items()}
            best = min(dist, key=dist.get)
            assert best == color, f"{name}: roof mean {mean.round(1)} is closest to {best}, not {color} ({dist})"
    finally:
        sim.close()


# ------------------------------------------------------------------------------------------------ sky

def test_sky_pixels_at_the_horizon_have_infinite_depth_and_no_object() -> None:
    sim = BuiltinSimulator(NOISY)  # noise must not make sky depth finite
    try:
        sim.reset(scenario())
        frame = sim.render(mission.CameraPose.from_angles(0.0, 0.0, 2.0, 0.7, 0.0))
        rows = np.arange(frame.intrinsics.height) + 0.5
        above = rows < frame.intrinsics.cy   # rays pointing up
        assert above.sum() == frame.intrinsics.height // 2
        assert np.all(np.isposinf(frame.depth[above]))
        assert np.all(frame.seg[above] == 0)
        below = frame.depth[~above]
        assert np.all(np.isfinite(below)) and np.all(below > 0)
        assert np.all(frame.seg[~above] == object_id(sim, "ground"))
    finally:
        sim.close()


# ------------------------------------------------------------------------------------------------ determinism

@pytest.mark.parametrize("weather", ["clear", "rain"])
def test_rendering_is_deterministic_per_frame_index(weather: str) -> None:
    scen = scenario([car("car1", "suv", "yellow", 3.0, 2.0, 0.3)], weather=weather)
    cam = mission.CameraPose.from_angles(-5.0, -5.0, 12.0, 0.7, -0.9)
    a, b = BuiltinSimulator(NOISY), BuiltinSimulator(NOISY)
    try:
        a.reset(scen)
        b.reset(scen)
        fa, fb = a.render(cam), b.render(cam)
        assert fa.index == fb.index == 1  # reset rendered frame 0
        assert np.array_equal(fa.rgb, fb.rgb)
        assert np.array_equal(fa.depth, fb.depth)
        assert np.array_equal(fa.seg, fb.seg)
        fa2 = a.render(cam)
        assert fa2.index == 2
        assert not np.array_equal(fa.rgb, fa2.rgb), "rgb noise should change with the frame index"
        assert not np.array_equal(fa.depth, fa2.depth), "depth noise should change with the frame index"
        assert np.array_equal(fa.seg, fa2.seg)
        # the noise is noise: small, not a different image
        diff = np.abs(fa.rgb.astype(int) - fa2.rgb.astype(int))
        assert diff.mean() < 25
        # a reset starts the frame sequence again
        a.reset(scen)
        fa3 = a.render(cam)
        assert fa3.index == 1 and np.array_equal(fa3.rgb, fa.rgb) and np.array_equal(fa3.depth, fa.depth)
    finally:
        a.close()
        b.close()


def test_the_render_threads_share_the_work_without_changing_a_pixel(monkeypatch) -> None:
    """One render thread or two, with the sun's shadow map cast in many chunks: the same frames, bit for bit."""
    import sim.render

    monkeypatch.setattr(sim.render, "_SHADOW_CHUNK_RAYS", 4096)  # many chunks, so that both threads cast some
    scen = scenario([car("car1", "suv", "yellow", 3.0, 2.0, 0.3)], generate=True)
    cam = mission.CameraPose.from_angles(-5.0, -5.0, 30.0, 0.7, -0.9)
    one, two = (BuiltinSimulator(NOISY.model_copy(update={"render_threads": n})) for n in (1, 2))
    try:
        one.reset(scen)
        two.reset(scen)
        fa, fb = one.render(cam), two.render(cam)
        assert fa.rgb.std() > 0 and np.array_equal(fa.rgb, fb.rgb)
        assert np.array_equal(fa.depth, fb.depth) and np.array_equal(fa.seg, fb.seg)
    finally:
        one.close()
        two.close()


def _thread_nices() -> dict[int, int]:
    """Thread id -> nice value of every thread of this process (Linux, /proc/self/task/*/stat field 19)."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as fh:
                out[int(tid)] = int(fh.read().rsplit(")", 1)[1].split()[16])
        except (FileNotFoundError, ProcessLookupError):  # a thread (another test's pool) that ended since the
            continue  # listing: before the open (ENOENT) or between the open and the read (ESRCH)
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="nice is per thread on Linux only")
@pytest.mark.parametrize("threads", [1, 2])
def test_lower_render_priority_keeps_pixels_and_lowers_only_the_render_threads(threads: int) -> None:
    scen = scenario([car("car1", "suv", "yellow", 3.0, 2.0, 0.3)], weather="rain")
    cam = mission.CameraPose.from_angles(-5.0, -5.0, 12.0, 0.7, -0.9)
    base = os.getpriority(os.PRIO_PROCESS, 0)
    plain = BuiltinSimulator(NOISY.model_copy(update={"render_threads": threads}))
    nice = BuiltinSimulator(NOISY.model_copy(update={"render_threads": threads, "render_nice": 7}))
    try:
        before = _thread_nices()
        plain.reset(scen)
        nice.reset(scen)
        fa, fb = plain.render(cam), nice.render(cam)
        assert np.array_equal(fa.rgb, fb.rgb) and np.array_equal(fa.depth, fb.depth) and np.array_equal(fa.seg, fb.seg)
        new = {tid: n for tid, n in _thread_nices().items() if tid not in before}
        assert sum(n == min(19, base + 7) for n in new.values()) == threads  # the niced renderer's threads only
        assert os.getpriority(os.PRIO_PROCESS, 0) == base  # the calling thread keeps its priority
    finally:
        plain.close()
        nice.close()


# ------------------------------------------------------------------------------------------------ weather

CONDITIONS = [("clear", "day"), ("fog", "day"), ("snow", "day"), ("rain", "day"), ("clear", "dusk"),
              ("clear", "night")]


@pytest.fixture(scope="module")
def weather_frames() -> tuple[dict[tuple[str, str], mission.Frame], dict[int, str]]:
    """The same camera pose in generated world 50000 under each condition (no sensor noise)."""
    sim = BuiltinSimulator(SimConfig(width=160, height=120, sensor_noise=False, segmentation=True,
                                     shadow_resolution_m=1.0))
    cam = mission.CameraPose.from_angles(0.0, 0.0, 30.0, 0.3, -0.3)
    frames = {}
    names: dict[int, str] = {}
    try:
        for weather, tod in CONDITIONS:
            sim.reset(scenario(generate=True, seed=50000, size_m=500.0, weather=weather, time_of_day=tod))
            frames[(weather, tod)] = sim.render(cam)
            if not names:
                names = sim.object_names()
            else:
                assert sim.object_names() == names
    finally:
        sim.close()
    return frames, names


def _lum(frame: mission.Frame) -> np.ndarray:
    return frame.rgb.astype(np.float64).mean(axis=2)


def test_weather_does_not_change_geometry(weather_frames) -> None:
    frames, _ = weather_frames
    base = frames[("clear", "day")]
    assert np.isinf(base.depth).any() and np.isfinite(base.depth).any()  # the view has sky and scene
    for key, f in frames.items():
        assert np.array_equal(f.seg, base.seg), key
        assert np.array_equal(f.depth, base.depth), key
        if key != ("clear", "day"):
            assert not np.array_equal(f.rgb, base.rgb), f"{key} looks exactly like clear day"


def test_fog_lowers_contrast_with_distance(weather_frames) -> None:
    frames, _ = weather_frames
    depth = frames[("clear", "day")].depth
    far = np.isfinite(depth) & (depth > 150.0)
    near = depth < 60.0
    assert far.sum() > 500 and near.sum() > 500
    clear, fog = _lum(frames[("clear", "day")]), _lum(frames[("fog", "day")])
    assert fog[far].std() < 0.5 * clear[far].std()
    assert fog[far].std() < fog[near].std()
    # and relative to clear weather, fog flattens the far scene more than the near one
    assert fog[far].std() / clear[far].std() < fog[near].std() / clear[near].std()


def test_night_is_much_darker_than_day(weather_frames) -> None:
    frames, _ = weather_frames
    day, night = _lum(frames[("clear", "day")]).mean(), _lum(frames[("clear", "night")]).mean()
    assert night < 0.4 * day, f"night mean {night:.1f} vs day {day:.1f}"


def test_snow_covered_ground_is_brighter_than_clear(weather_frames) -> None:
    frames, names = weather_frames
    ground_id = [i for i, n in names.items() if n == "ground"][0]
    ground = frames[("clear", "day")].seg == ground_id
    near = ground & (frames[("clear", "day")].depth < 60.0)  # little haze there
    assert near.sum() > 1000
    clear, snow = _lum(frames[("clear", "day")]), _lum(frames[("snow", "day")])
    assert snow[ground].mean() > clear[ground].mean() + 40
    assert snow[near].mean() > clear[near].mean() + 50
    # the grass is covered, not just hazy: its green is gone
    rgb_clear = frames[("clear", "day")].rgb[near].astype(np.float64)
    rgb_snow = frames[("snow", "day")].rgb[near].astype(np.float64)
    green_clear = (rgb_clear[:, 1] - rgb_clear[:, 2]).mean()
    green_snow = (rgb_snow[:, 1] - rgb_snow[:, 2]).mean()
    assert green_clear > 30 and green_snow < 0.25 * green_clear


def test_dusk_sky_is_warm_and_day_sky_is_blue(weather_frames) -> None:
    frames, _ = weather_frames
    sky = np.isinf(frames[("clear", "day")].depth)
    day = frames[("clear", "day")].rgb[sky].astype(np.float64).mean(axis=0)
    dusk = frames[("clear", "dusk")].rgb[sky].astype(np.float64).mean(axis=0)
    assert day[2] > day[0] and dusk[0] > dusk[2]


# ------------------------------------------------------------------------------------------------ Frame

@pytest.fixture(scope="module")
def valid_frame(bare: BuiltinSimulator) -> mission.Frame:
    frame = bare.render(mission.CameraPose.from_angles(0.0, 0.0, 10.0, 0.0, -1.0))
    assert frame.seg is not None
    return frame


@pytest.mark.parametrize("field, bad", [
    ("rgb", lambda f: f.rgb.astype(np.float32)),
    ("rgb", lambda f: f.rgb.astype(np.int32)),
    ("rgb", lambda f: f.rgb[:, :, :1].copy()),
    ("rgb", lambda f: f.rgb.transpose(1, 0, 2).copy()),
    ("rgb", lambda f: f.rgb[:-1].copy()),
    ("depth", lambda f: f.depth.astype(np.float64)),
    ("depth", lambda f: f.depth[:, :, None].copy()),
    ("depth", lambda f: f.depth.T.copy()),
    ("seg", lambda f: f.seg.astype(np.int64)),
    ("seg", lambda f: f.seg.astype(np.uint8)),
    ("seg", lambda f: f.seg[:, 1:].copy()),
])
def test_frame_rejects_wrong_dtype_or_shape(valid_frame: mission.Frame, field: str, bad) -> None:
    with pytest.raises(ValueError, match=field):
        dataclasses.replace(valid_frame, **{field: bad(valid_frame)})


def test_frame_accepts_valid_arrays_and_no_seg(valid_frame: mission.Frame) -> None:
    f = dataclasses.replace(valid_frame, seg=None)
    assert f.seg is None
    g = dataclasses.replace(valid_frame, rgb=valid_frame.rgb.copy())
    assert g.rgb.shape == (48, 64, 3)


def test_frame_rejects_arrays_not_matching_other_intrinsics(valid_frame: mission.Frame) -> None:
    other = mission.CameraIntrinsics.from_fov(32, 24)
    with pytest.raises(ValueError):
        dataclasses.replace(valid_frame, intrinsics=other)
