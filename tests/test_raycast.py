"""sim.raycast: the renderer's Embree scene gives embreex's hits bit for bit, and casts without the GIL."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh
from hypothesis import given, settings
from hypothesis import strategies as st

from mission import GeneratorRequest, generate_scenario
from mission.camera import pixel_rays
from sim import BuiltinSimulator, SimConfig
from sim.raycast import RayScene


@pytest.fixture(scope="module")
def world() -> tuple[np.ndarray, BuiltinSimulator]:
    sim = BuiltinSimulator(SimConfig(width=160, height=120))
    sim.reset(generate_scenario(GeneratorRequest(seed=50003)))
    yield np.ascontiguousarray(sim.mesh.triangles, dtype=np.float32), sim
    sim.close()


def _embreex(triangles: np.ndarray) -> rtcs.EmbreeScene:
    scene = rtcs.EmbreeScene()
    TriangleMesh(scene, triangles)
    return scene


def test_camera_rays_hit_what_embreex_hits_bit_for_bit(world) -> None:
    triangles, sim = world
    ours, theirs = RayScene(triangles), _embreex(triangles)
    rays = pixel_rays(sim.intrinsics).reshape(-1, 3).astype(np.float32)
    rng = np.random.default_rng(3)
    for _ in range(6):  # cameras over the world, looking down at random angles
        a = rng.uniform(0, 2 * np.pi)
        c, s = np.cos(a), np.sin(a)
        rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
        dirs = np.ascontiguousarray(rays @ rotation.T.astype(np.float32))
        origin = np.array([*rng.uniform(-200, 200, 2), rng.uniform(20, 60)], dtype=np.float32)
        hit = ours.cast(origin, dirs)
        ref = theirs.run(np.broadcast_to(origin, dirs.shape).copy(), dirs, output=1)
        assert (hit.prim >= 0).mean() > 0.5
        np.testing.assert_array_equal(hit.prim, ref["primID"])
        np.testing.assert_array_equal(hit.tfar.view(np.uint32), ref["tfar"].view(np.uint32))


def test_parallel_rays_from_many_origins_match_embreex(world) -> None:
    """The shadow map's form: one direction, an origin per ray."""
    triangles, _ = world
    ours, theirs = RayScene(triangles), _embreex(triangles)
    rng = np.random.default_rng(4)
    origins = np.column_stack([rng.uniform(-250, 250, (5000, 2)), np.full(5000, 80.0)]).astype(np.float32)
    direction = np.array([0.3, -0.2, -0.93], dtype=np.float32)
    hit = ours.cast(origins, direction)
    ref = theirs.run(origins, np.broadcast_to(direction, origins.shape).copy(), output=1)
    np.testing.assert_array_equal(hit.prim, ref["primID"])
    np.testing.assert_array_equal(hit.tfar.view(np.uint32), ref["tfar"].view(np.uint32))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=9, max_size=9), st.floats(0.2, 0.6), st.floats(0.2, 0.6),
       st.floats(1.0, 100.0))
def test_a_ray_at_a_point_of_a_triangle_hits_it_at_that_distance(v, a, b, back) -> None:
    tri = np.array(v, dtype=np.float64).reshape(1, 3, 3)
    e1, e2 = tri[0, 1] - tri[0, 0], tri[0, 2] - tri[0, 0]
    normal = np.cross(e1, e2)
    area = np.linalg.norm(normal)
    if area < 1.0 or a + b > 0.9 or min(np.linalg.norm(e1), np.linalg.norm(e2), np.linalg.norm(e2 - e1)) ** 2 < 0.2 * area:
        return  # thin or tiny triangles: the point may sit within float error of an edge
    point = tri[0, 0] + a * e1 + b * e2
    normal /= area
    origin = point + back * normal
    hit = RayScene(tri).cast(origin, -normal)
    assert hit.prim.tolist() == [0]
    assert hit.tfar[0] == pytest.approx(back, rel=1e-4, abs=1e-3)
    away = RayScene(tri).cast(origin, normal)
    assert away.prim.tolist() == [-1]


def test_the_gil_is_released_while_rays_are_cast(world) -> None:
    """This thread keeps running Python while another casts (embreex's loop holds the GIL throughout: the
    longest pause here would be the whole cast)."""
    triangles, _ = world
    scene = RayScene(triangles)
    rng = np.random.default_rng(5)
    n = 3_000_000
    origins = np.column_stack([rng.uniform(-250, 250, (n, 2)), np.full(n, 60.0)]).astype(np.float32)
    down = np.array([0.0, 0.0, -1.0])
    scene.cast(origins[:10], down)  # compiled (or loaded from numba's cache) before anything is timed
    span: list[float] = []

    def cast() -> None:
        t0 = time.perf_counter()
        scene.cast(origins, down)
        span.extend((t0, time.perf_counter()))

    worker = threading.Thread(target=cast)
    stamps = [time.perf_counter()]
    worker.start()
    while worker.is_alive():
        now = time.perf_counter()
        if now - stamps[-1] > 1e-4:  # a stamp every 0.1 ms at most: the list stays short
            stamps.append(now)
    worker.join()
    t0, t1 = span
    inside = np.array([t for t in stamps if t0 <= t <= t1])
    assert len(inside) > 2
    longest = max(np.diff(np.concatenate([[t0], inside, [t1]])))
    assert longest < 0.5 * (t1 - t0), (longest, t1 - t0)


def test_bad_input_is_refused_with_a_clear_error() -> None:
    with pytest.raises(ValueError, match="N x 3 x 3"):
        RayScene(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="N x 3 x 3"):
        RayScene(np.zeros((0, 3, 3)))
    scene = RayScene(np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], dtype=np.float32))
    with pytest.raises(ValueError, match="same number of rows"):
        scene.cast(np.zeros((3, 3)), np.ones((2, 3)))
    assert scene.cast(np.zeros((0, 3)), np.zeros((0, 3))).prim.shape == (0,)
    scene.close()
    scene.close()
    with pytest.raises(RuntimeError, match="after close"):
        scene.cast(np.zeros(3), np.ones(3))
