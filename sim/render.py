"""CPU renderer: embree ray casting of the scene mesh, Lambert shading, shadow map, weather effects."""

from __future__ import annotations

import math
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh

from mission.camera import pixel_rays
from mission.frame import CameraIntrinsics, CameraPose

from .lighting import Conditions
from .scene import SceneMesh

_LAMP_RGB = np.array([1.0, 0.74, 0.42], dtype=np.float32)
_LAMP_RADIUS_M = 7.0
_SHADOW_MAX_TEXELS = 8_000_000
_SHADOW_CHUNK_RAYS = 1_000_000


@dataclass(frozen=True)
class RenderOutput:
    """The three images of one frame."""

    rgb: np.ndarray     # H x W x 3 uint8
    depth: np.ndarray   # H x W float32, planar metres; +inf where the ray hits nothing (sky)
    seg: np.ndarray     # H x W int32 object ids, 0 = none


def _mat3(a: np.ndarray, m: np.ndarray) -> np.ndarray:
    """a (N x 3) @ m (3 x 3) without BLAS (OpenBLAS threads fight the render threads), one output column at a
    time: a[:, 0] m[0, j] + a[:, 1] m[1, j] + a[:, 2] m[2, j], summed in that order (long inner loops)."""
    x, y, z = a[:, 0], a[:, 1], a[:, 2]
    out = np.empty(a.shape, dtype=np.result_type(a, m))
    for j in range(3):
        out[:, j] = x * m[0, j] + y * m[1, j] + z * m[2, j]
    return out


def _along(origin: np.ndarray, dirs: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The points origin + dirs * t (dirs N x 3, t (N,)), one coordinate at a time."""
    out = np.empty(dirs.shape, dtype=np.result_type(origin, dirs, t))
    for k in range(3):
        out[:, k] = origin[k] + dirs[:, k] * t
    return out


def _lower_priority(nice: int) -> None:
    """Raise the calling thread's nice value by `nice` (Linux: nice is per thread), at most to 19."""
    if nice:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + nice))


class _ShadowMap:
    """Orthographic depth map seen from the sun, for shadows on every surface (soft-edged by 2x2 PCF)."""

    def __init__(self, scene: rtcs.EmbreeScene, sun: np.ndarray, half: float, top: float, res: float,
                 pool: ThreadPoolExecutor | None = None, threads: int = 1) -> None:
        """Cast the map's rays in chunks of rows, on `pool`'s `threads` threads when there are several; the
        chunks in flight together hold at most _SHADOW_CHUNK_RAYS rays (bounded memory whatever the world size)."""
        s = sun / np.linalg.norm(sun)
        e1 = np.cross(s, [0.0, 0.0, 1.0])
        e1 = e1 / np.linalg.norm(e1) if np.linalg.norm(e1) > 1e-6 else np.array([1.0, 0.0, 0.0])
        e2 = np.cross(s, e1)
        corners = np.array([[x, y, z] for x in (-half, half) for y in (-half, half) for z in (0.0, top)])
        a, b, c = corners @ e1, corners @ e2, corners @ s
        self.basis = np.stack([e1, e2, s]).astype(np.float32)
        span_a, span_b = a.max() - a.min(), b.max() - b.min()
        res = max(res, math.sqrt(span_a * span_b / _SHADOW_MAX_TEXELS))  # big worlds get coarser texels
        self.a0, self.b0, self.res = a.min(), b.min(), res
        na, nb = int(math.ceil(span_a / res)), int(math.ceil(span_b / res))
        cmax = c.max() + 5.0
        depth = np.empty(na * nb, dtype=np.float32)
        direction = -s.astype(np.float32)
        parallel = pool is not None and threads > 1
        rows_per_chunk = max(1, _SHADOW_CHUNK_RAYS // (na * (threads if parallel else 1)))

        def chunk(r0: int) -> None:
            r1 = min(nb, r0 + rows_per_chunk)
            ga, gb = np.meshgrid(self.a0 + (np.arange(na) + 0.5) * res, self.b0 + (np.arange(r0, r1) + 0.5) * res)
            origins = (ga.reshape(-1, 1) * e1 + gb.reshape(-1, 1) * e2 + cmax * s).astype(np.float32)
            hit = scene.run(origins, np.broadcast_to(direction, origins.shape).copy(), output=1)
            depth[r0 * na:r1 * na] = np.where(hit["primID"] >= 0, cmax - hit["tfar"], -np.inf)

        starts = range(0, nb, rows_per_chunk)
        list(pool.map(chunk, starts) if parallel else map(chunk, starts))  # each chunk writes its own rows
        self.map = depth.reshape(nb, na)

    def shadowed(self, points: np.ndarray, cos_incidence: np.ndarray) -> np.ndarray:
        """Fraction (0-1) of each point (N x 3) hidden from the sun: 2x2 percentage-closer filtering."""
        abc = _mat3(points, self.basis.T)
        inv = np.float32(1.0 / self.res)
        fa = (abc[:, 0] - np.float32(self.a0)) * inv - np.float32(0.5)
        fb = (abc[:, 1] - np.float32(self.b0)) * inv - np.float32(0.5)
        ia, ib = np.floor(fa), np.floor(fb)
        wa, wb = fa - ia, fb - ib
        na, nb = self.map.shape[1] - 1, self.map.shape[0] - 1
        ia0 = np.clip(ia.astype(np.int32), 0, na - 1)
        ib0 = np.clip(ib.astype(np.int32), 0, nb - 1)
        cos = np.clip(cos_incidence, np.float32(0.05), np.float32(1.0))
        bias = np.float32(0.06) + np.float32(1.5 * self.res) * np.minimum(np.sqrt(1.0 - cos * cos) / cos,
                                                                          np.float32(6.0))
        c = abc[:, 2] + bias
        flat = self.map.ravel()
        i00 = ib0 * np.int32(self.map.shape[1]) + ia0
        s00, s01 = c < flat.take(i00), c < flat.take(i00 + 1)
        i10 = i00 + np.int32(self.map.shape[1])
        s10, s11 = c < flat.take(i10), c < flat.take(i10 + 1)
        top = s00 + (s01.astype(np.float32) - s00) * wa
        bottom = s10 + (s11.astype(np.float32) - s10) * wa
        return top + (bottom - top) * wb


class _Overlays:
    """Per-resolution banks of noise, rain streaks and snow flakes, cropped at random each frame."""

    def __init__(self, height: int, width: int, seed: int, rain: bool, snow: bool) -> None:
        rng = np.random.default_rng([seed, height, width, 0x0E1A])
        self.h, self.w = height, width
        self.noise = rng.standard_normal((2 * height, 2 * width, 4), dtype=np.float32)
        scale = height / 240.0
        self.rain = self._streaks(rng, scale) if rain else None
        self.snow = self._flakes(rng, scale) if snow else None

    def _streaks(self, rng: np.random.Generator, scale: float) -> np.ndarray:
        layer = np.zeros((2 * self.h, 2 * self.w), dtype=np.float32)
        n = int(layer.size / 260)
        xs, ys = rng.integers(0, 2 * self.w, n), rng.integers(0, 2 * self.h, n)
        lengths, vals = rng.uniform(6, 18, n) * scale, rng.uniform(0.25, 1.0, n)
        angle = 0.25
        for x, y, ln, v in zip(xs, ys, lengths, vals):
            x1, y1 = int(x + ln * math.sin(angle)), int(y + ln * math.cos(angle))
            cv2.line(layer, (int(x), int(y)), (x1, y1), float(v), 1, cv2.LINE_AA)
        return cv2.GaussianBlur(layer, (3, 3), 0.6)

    def _flakes(self, rng: np.random.Generator, scale: float) -> np.ndarray:
        layer = np.zeros((2 * self.h, 2 * self.w), dtype=np.float32)
        n = int(layer.size / 420)
        xs, ys = rng.integers(0, 2 * self.w, n), rng.integers(0, 2 * self.h, n)
        radii, vals = np.maximum(1, (rng.uniform(0.6, 2.2, n) * scale).astype(int)), rng.uniform(0.4, 1.0, n)
        for x, y, r, v in zip(xs, ys, radii, vals):
            cv2.circle(layer, (int(x), int(y)), int(r), float(v), -1, cv2.LINE_AA)
        return cv2.GaussianBlur(layer, (3, 3), 0.8)

    def crop(self, bank: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        y, x = int(rng.integers(0, self.h)), int(rng.integers(0, self.w))
        return bank[y:y + self.h, x:x + self.w]


class Renderer:
    """Renders RGB, planar depth and instance ids of a scene mesh under given conditions."""

    def __init__(self, mesh: SceneMesh, conditions: Conditions, seed: int, world_half: float,
                 street_lamps: np.ndarray | None = None, shadow_resolution_m: float = 0.3,
                 threads: int = 2, nice: int = 0) -> None:
        self.conditions = conditions
        self.seed = seed
        self._scene = rtcs.EmbreeScene()
        TriangleMesh(self._scene, np.ascontiguousarray(mesh.triangles, dtype=np.float32))
        self._ids = np.concatenate([mesh.object_ids, np.zeros(1, dtype=np.int32)])  # index -1 -> 0 (sky)
        normals = mesh.normals
        base = mesh.colors.astype(np.float32).copy()
        kinds = mesh.kinds()[mesh.object_ids]
        if conditions.snow_cover > 0:
            up = np.clip((normals[:, 2] - 0.3) / 0.7, 0, 1) * (kinds != "car")
            base += (np.array([0.92, 0.93, 0.96], dtype=np.float32) - base) * (conditions.snow_cover * up)[:, None]
        sun = np.array(conditions.sun_direction, dtype=np.float32)
        self._ndl = np.clip(normals @ sun, 0.0, 1.0)
        ambient = np.array(conditions.ambient_rgb, dtype=np.float32)
        sun_rgb = np.array(conditions.sun_rgb, dtype=np.float32)
        pad = np.zeros((1, 3), dtype=np.float32)  # row -1: the sentinel that misses (sky) read
        self._lit = np.concatenate([base * (ambient + sun_rgb * self._ndl[:, None]), pad])
        self._unlit = np.concatenate([base * ambient, pad])
        self._base = np.concatenate([base, pad])
        self._ndl = np.concatenate([self._ndl, np.ones(1, dtype=np.float32)])
        self.threads = max(1, threads)
        self.nice = nice if sys.platform.startswith("linux") else 0  # a per-thread value on Linux only
        self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="neusis-render",
                                        initializer=_lower_priority, initargs=(self.nice,))
        self._shadow = None
        if conditions.shadows and sun[2] > 0.05:
            top = float(mesh.triangles[..., 2].max())
            self._shadow = _ShadowMap(self._scene, sun.astype(np.float64), world_half, top, shadow_resolution_m,
                                      self._pool, self.threads)
        self._lamps = None
        if conditions.street_lights > 0 and street_lamps is not None and len(street_lamps):
            self._lamps = self._lamp_map(street_lamps, world_half)
        self._rays: dict[CameraIntrinsics, np.ndarray] = {}
        self._overlays: dict[tuple[int, int], _Overlays] = {}

    def _lamp_map(self, lamps: np.ndarray, half: float, res: float = 0.5) -> tuple[np.ndarray, float, float]:
        n = int(math.ceil(2 * half / res))
        impulses = np.zeros((n, n), dtype=np.float32)
        ix = np.clip(((lamps[:, 0] + half) / res).astype(int), 0, n - 1)
        iy = np.clip(((lamps[:, 1] + half) / res).astype(int), 0, n - 1)
        np.add.at(impulses, (iy, ix), 1.0)
        k = int(3 * _LAMP_RADIUS_M / res)
        yy, xx = np.mgrid[-k:k + 1, -k:k + 1] * res
        kernel = (1.0 / (1.0 + (xx * xx + yy * yy) / _LAMP_RADIUS_M ** 2) ** 1.5).astype(np.float32)
        light = cv2.filter2D(impulses, -1, kernel, borderType=cv2.BORDER_CONSTANT)
        return light * self.conditions.street_lights, -half, res

    def _camera_rays(self, intr: CameraIntrinsics) -> np.ndarray:
        """Camera-frame rays with unit z (so that the hit distance is planar depth), one per pixel."""
        if intr not in self._rays:
            self._rays[intr] = pixel_rays(intr).reshape(-1, 3).astype(np.float32)
        return self._rays[intr]

    def render(self, camera: CameraPose, intr: CameraIntrinsics, frame_index: int = 0,
               noise: bool = True) -> RenderOutput:
        """Render one frame; `frame_index` seeds the per-frame noise, rain and snow."""
        c = self.conditions
        h, w = intr.height, intr.width
        rng = np.random.default_rng([self.seed, frame_index, 0xF7A3])
        if (h, w) not in self._overlays:
            self._overlays[(h, w)] = _Overlays(h, w, self.seed, c.rain > 0, c.snow > 0)
        ov = self._overlays[(h, w)]
        layers = _FrameLayers(
            rain=ov.crop(ov.rain, rng) if ov.rain is not None else None,
            snow=ov.crop(ov.snow, rng) if ov.snow is not None else None,
            noise=ov.crop(ov.noise, rng) if noise else None)
        rays = self._camera_rays(intr)
        rotation = camera.rotation.T.astype(np.float32)
        origin = camera.position.astype(np.float32)
        rgb = np.empty((h, w, 3), dtype=np.uint8)
        depth = np.empty((h, w), dtype=np.float32)
        seg = np.empty((h, w), dtype=np.int32)
        bands = np.array_split(np.arange(h), self.threads)
        jobs = [(int(b[0]), int(b[-1]) + 1) for b in bands if len(b)]

        def band(rows: tuple[int, int]) -> None:
            r0, r1 = rows
            dirs = _mat3(rays[r0 * w:r1 * w], rotation)
            out = self._shade(origin, dirs, (r0, r1), layers)
            rgb[r0:r1], depth[r0:r1], seg[r0:r1] = (a.reshape((r1 - r0, w) + a.shape[1:]) for a in out)

        if len(jobs) == 1 and not self.nice:
            band(jobs[0])
        else:
            list(self._pool.map(band, jobs))
        return RenderOutput(rgb=rgb, depth=depth, seg=seg)

    def _shade(self, origin: np.ndarray, dirs: np.ndarray, rows: tuple[int, int],
               layers: "_FrameLayers") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cast and shade the rays of one band of image rows: flat (N x 3) rgb, (N,) depth, (N,) ids."""
        c = self.conditions
        origins = np.broadcast_to(origin, dirs.shape).copy()
        hit = self._scene.run(origins, np.ascontiguousarray(dirs), output=1)
        prim, t = hit["primID"], hit["tfar"]
        ok = prim >= 0
        # Work on every pixel (no boolean indexing, which is slow); misses read the sentinel row -1.
        face = np.where(ok, prim, -1)
        color = self._lit.take(face, axis=0)  # take: a quarter of fancy indexing's time
        if self._shadow is not None or self._lamps is not None:
            points = _along(origin, dirs, np.where(ok, t, np.float32(0.0)))
            if self._shadow is not None:
                shade = self._shadow.shadowed(points, self._ndl.take(face))
                color += (self._unlit.take(face, axis=0) - color) * shade[:, None]
            if self._lamps is not None:
                light, lo, res = self._lamps
                ix = np.clip(((points[:, 0] - lo) / res).astype(np.int32), 0, light.shape[1] - 1)
                iy = np.clip(((points[:, 1] - lo) / res).astype(np.int32), 0, light.shape[0] - 1)
                fade = 1.0 / (1.0 + (points[:, 2] / np.float32(4.0)) ** 2)  # lamps light the ground most
                color += self._base.take(face, axis=0) * ((light[iy, ix] * fade)[:, None] * _LAMP_RGB)
        if not ok.all():
            sky = ~ok
            sky_dirs = dirs[sky]
            elev = np.clip(sky_dirs[:, 2] / np.linalg.norm(sky_dirs, axis=1), 0.0, 1.0) ** 0.6
            zen, hor = np.array(c.sky_zenith, np.float32), np.array(c.sky_horizon, np.float32)
            color[sky] = hor + (zen - hor) * elev[:, None]
        depth = np.where(ok, t, np.float32(np.inf))
        img = color
        if c.fog_density > 0:  # extinction along the ray: planar depth times the ray's length
            distance = np.minimum(depth, np.float32(1e4)) * np.sqrt((dirs * dirs).sum(axis=1))
            trans = np.exp(np.float32(-c.fog_density) * distance)[:, None]
            img = img * trans + np.array(c.fog_rgb, np.float32) * (1.0 - trans)
        if c.saturation != 1.0:
            grey = img.mean(axis=1, keepdims=True)
            img = grey + (img - grey) * np.float32(c.saturation)
        r0, r1 = rows
        level = np.float32(np.clip(max(c.fog_rgb) if c.fog_density else max(c.sky_horizon), 0.05, 1.0))
        if layers.rain is not None:
            s = layers.rain[r0:r1].reshape(-1, 1)
            img = img * (1.0 - np.float32(0.25 * c.rain) * s) + (np.float32(0.55 * c.rain) * level) * s
        if layers.snow is not None:
            s = layers.snow[r0:r1].reshape(-1, 1) * np.float32(c.snow)
            img = img * (1.0 - s) + (np.float32(0.95) * level + np.float32(0.05)) * s
        img = img * np.float32(c.exposure)
        if layers.noise is not None:
            n = layers.noise[r0:r1].reshape(-1, 4)
            sigma = np.float32(c.noise_std * c.exposure) + np.sqrt(np.clip(img, 0.0, 1.0)) * np.float32(0.012)
            img = img + n[:, :3] * sigma
            depth = depth * (1.0 + np.float32(c.depth_noise_rel) * n[:, 3])
        rgb = (np.clip(img, 0.0, 1.0) * np.float32(255.0) + np.float32(0.5)).astype(np.uint8)
        return rgb, depth.astype(np.float32, copy=False), self._ids.take(face)

    def close(self) -> None:
        """Stop the worker threads."""
        self._pool.shutdown(wait=False)


@dataclass(frozen=True)
class _FrameLayers:
    """This frame's crops of the overlay banks (full image size)."""

    rain: np.ndarray | None
    snow: np.ndarray | None
    noise: np.ndarray | None
