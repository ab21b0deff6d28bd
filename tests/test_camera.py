"""Pinhole camera maths (mission.camera): back-projection and projection invert each other at pixel
centres, points behind the camera are flagged, and the renderer's depth agrees with the shared rays.

Conventions: ENU world; camera axes x right, y down, z forward; planar depth; pixel (u, v) has its
centre at (u + 0.5, v + 0.5).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.camera import backproject, pixel_grid, pixel_rays, project
from mission.frame import CameraIntrinsics, CameraPose
from sim import BuiltinSimulator, SimConfig
from tools.geometry import pixel_points

from tests.scenes import bare_scenario

SIM = SimConfig(width=64, height=48, sensor_noise=False, segmentation=True, shadow_resolution_m=1.0)


def rolled(camera: CameraPose, roll: float) -> CameraPose:
    """The same camera turned by `roll` (rad) about its optical axis."""
    c, s = math.cos(roll), math.sin(roll)
    return CameraPose(camera.position, camera.rotation @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]))


angles = st.floats(-math.pi, math.pi)
cameras = st.builds(lambda x, y, z, yaw, pitch, roll: rolled(CameraPose.from_angles(x, y, z, yaw, pitch), roll),
                    st.floats(-250, 250), st.floats(-250, 250), st.floats(0.5, 120), angles,
                    st.floats(-1.55, 1.55), angles)


@st.composite
def intrinsics(draw: st.DrawFn) -> CameraIntrinsics:
    w, h = draw(st.integers(8, 1280)), draw(st.integers(8, 960))
    if draw(st.booleans()):
        return CameraIntrinsics.from_fov(w, h, draw(st.floats(0.2, 2.8)))
    return CameraIntrinsics(w, h, draw(st.floats(20, 2000)), draw(st.floats(20, 2000)),
                            draw(st.floats(0, w)), draw(st.floats(0, h)))


@st.composite
def pixels(draw: st.DrawFn) -> tuple[CameraIntrinsics, np.ndarray, np.ndarray, np.ndarray]:
    """Intrinsics, and a few pixels of that image with planar depths."""
    k = draw(intrinsics())
    n = draw(st.integers(1, 20))
    u = np.array(draw(st.lists(st.integers(0, k.width - 1), min_size=n, max_size=n)))
    v = np.array(draw(st.lists(st.integers(0, k.height - 1), min_size=n, max_size=n)))
    d = np.array(draw(st.lists(st.floats(0.05, 2000), min_size=n, max_size=n)))
    return k, u, v, d


@settings(max_examples=300)
@given(cameras, pixels())
def test_projecting_a_back_projected_pixel_gives_its_centre(camera: CameraPose, px) -> None:
    k, u, v, d = px
    points = backproject(camera, k, u, v, d)
    assert points.shape == (len(u), 3)
    np.testing.assert_allclose(camera.world_to_camera(points)[:, 2], d, rtol=1e-9)  # planar depth
    uv, in_front = project(camera, k, points)
    assert in_front.all()
    np.testing.assert_allclose(uv, np.stack([u + 0.5, v + 0.5], axis=1), rtol=0, atol=1e-6)
    assert np.array_equal(np.floor(uv).astype(int), np.stack([u, v], axis=1))  # the pixel holding it


@settings(max_examples=200)
@given(cameras, pixels())
def test_points_behind_the_camera_are_flagged(camera: CameraPose, px) -> None:
    k, u, v, d = px
    ahead = backproject(camera, k, u, v, d)
    behind = 2 * camera.position - ahead  # mirrored through the camera centre: planar depth -d
    uv, in_front = project(camera, k, np.concatenate([ahead, behind]))
    assert in_front.tolist() == [True] * len(u) + [False] * len(u)
    assert np.isnan(uv[len(u):]).all() and np.isfinite(uv[:len(u)]).all()
    nearer, in_front = project(camera, k, ahead, min_depth=1.001 * float(d.max()))
    assert not in_front.any() and np.isnan(nearer).all()


@settings(max_examples=100)
@given(cameras, intrinsics(), st.data())
def test_pixel_rays_pass_through_the_pixel_centres_with_unit_depth(camera: CameraPose, k: CameraIntrinsics,
                                                                    data: st.DataObject) -> None:
    x0, y0 = data.draw(st.integers(0, k.width)), data.draw(st.integers(0, k.height))
    x1, y1 = data.draw(st.integers(x0, min(x0 + 50, k.width))), data.draw(st.integers(y0, min(y0 + 50, k.height)))
    rays = pixel_rays(k, (x0, y0, x1, y1))
    assert rays.shape == (y1 - y0, x1 - x0, 3) and rays.dtype == np.float64
    np.testing.assert_array_equal(rays[..., 2], 1.0)
    u, v = pixel_grid(k, (x0, y0, x1, y1))
    uv, in_front = project(camera, k, camera.position + rays.reshape(-1, 3) @ camera.rotation.T)
    assert in_front.all()
    np.testing.assert_allclose(uv, np.stack([u.ravel() + 0.5, v.ravel() + 0.5], axis=1), rtol=0, atol=1e-6)


def test_whole_image_is_the_default_region() -> None:
    k = CameraIntrinsics.from_fov(40, 30)
    np.testing.assert_array_equal(pixel_rays(k), pixel_rays(k, (0, 0, 40, 30)))
    u, v = pixel_grid(k)
    assert u.shape == v.shape == (30, 40) and (u[0, 0], v[0, 0], u[-1, -1], v[-1, -1]) == (0, 0, 39, 29)


def test_points_and_depths_keep_their_shape() -> None:
    k, camera = CameraIntrinsics.from_fov(40, 30), CameraPose.from_angles(1.0, 2.0, 30.0, 0.4, -1.0)
    u, v = pixel_grid(k, (3, 4, 9, 8))
    depth = np.full(u.shape, 12.0)
    depth[0, 0] = np.nan  # no return: no point
    points = backproject(camera, k, u, v, depth)
    assert points.shape == (4, 6, 3)
    assert np.isnan(points[0, 0]).all() and np.isfinite(points[1:]).all()


# -------------------------------------------------------------------------------------- the renderer's rays

@pytest.fixture(scope="module")
def bare() -> BuiltinSimulator:
    sim = BuiltinSimulator(SIM)
    sim.reset(bare_scenario([]))
    yield sim
    sim.close()


@settings(max_examples=25, deadline=None)
@given(x=st.floats(-30, 30), y=st.floats(-30, 30), z=st.floats(3, 40), yaw=angles,
       pitch=st.floats(-1.5, -0.5), roll=st.floats(-0.8, 0.8))
def test_rendered_depth_back_projects_onto_the_ground(bare: BuiltinSimulator, x: float, y: float, z: float,
                                                     yaw: float, pitch: float, roll: float) -> None:
    """Rolled, the ground's depth changes along rows and columns: a ray off by any part of a pixel misses."""
    frame = bare.render(rolled(CameraPose.from_angles(x, y, z, yaw, pitch), roll))
    u, v = pixel_grid(frame.intrinsics)
    ground = np.isfinite(frame.depth)
    assert ground.sum() > 0.5 * ground.size
    points = backproject(frame.camera, frame.intrinsics, u[ground], v[ground], frame.depth[ground])
    depth = frame.depth[ground].astype(np.float64)
    assert np.all(np.abs(points[:, 2]) < 1e-3 + 1e-5 * depth), f"max |z| {np.abs(points[:, 2]).max():.2e}"


@settings(max_examples=25, deadline=None)
@given(x=st.floats(-30, 30), y=st.floats(-30, 30), z=st.floats(3, 40), yaw=angles, pitch=st.floats(-1.5, 0.3))
def test_whole_frame_points_equal_those_of_the_whole_frame_region(bare: BuiltinSimulator, x: float, y: float,
                                                                  z: float, yaw: float, pitch: float) -> None:
    """The whole-frame path of `pixel_points` (cached rays) gives the bits of the region path, sky included."""
    frame = bare.render(CameraPose.from_angles(x, y, z, yaw, pitch))
    k = frame.intrinsics
    assert np.array_equal(pixel_points(frame), pixel_points(frame, (0, 0, k.width, k.height)), equal_nan=True)
