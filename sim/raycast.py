"""Ray casting of a triangle mesh with Embree 4, the library that embreex ships, with the GIL released.

embreex's `EmbreeScene.run` holds the GIL for its whole loop over the rays and fills five output arrays, so
the renderer's two threads cast one after the other and every other thread of the process waits. `RayScene`
builds the same scene in the same library (one device, the robust flag, embreex's vertex and index layout)
and casts each ray with `rtcIntersect1` in a loop compiled by numba that releases the GIL. The hits are
those of embreex bit for bit (`tests/test_raycast.py`; DESIGN.md, rendering).
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
from dataclasses import dataclass

import embreex
import numba
import numpy as np

#: Embree 4 constants (embree4/rtcore_*.h).
_SCENE_FLAG_ROBUST = 1 << 2  # embreex's EmbreeScene default
_GEOMETRY_TYPE_TRIANGLE = 0
_BUFFER_TYPE_INDEX, _BUFFER_TYPE_VERTEX = 0, 1
_FORMAT_UINT3, _FORMAT_FLOAT3 = 0x5003, 0x9003
_INVALID = np.uint32(0xFFFFFFFF)
#: 32-bit words of one RTCRayHit: the ray (12), the hit (Ng xyz, u, v, primID, geomID, instID, instPrimID),
#: rounded up to its 16-byte alignment.
_RAYHIT_WORDS = 24
_PRIM, _TFAR = 17, 8  # word offsets of hit.primID and ray.tfar


def _library_path() -> str:
    """The libembree4 shared library inside the installed embreex wheel (auditwheel's `embreex.libs`)."""
    base = os.path.dirname(embreex.__file__)
    found = sorted(glob.glob(base + ".libs/libembree4*.so*") + glob.glob(os.path.join(base, ".dylibs", "libembree4*"))
                   + glob.glob(os.path.join(base, "libembree4*")))
    if not found:
        raise ImportError(f"sim.raycast: no libembree4 shared library beside embreex ({base}); install the "
                          "embreex wheel from PyPI (pip install embreex), which ships it")
    return found[0]


@dataclass(frozen=True)
class _Embree:
    """The Embree 4 functions this module calls, with their ctypes signatures."""

    lib: ctypes.CDLL

    @classmethod
    def load(cls) -> "_Embree":
        lib = ctypes.CDLL(_library_path())
        vp, sz = ctypes.c_void_p, ctypes.c_size_t
        signatures = {
            "rtcNewDevice": (vp, [ctypes.c_char_p]), "rtcReleaseDevice": (None, [vp]),
            "rtcNewScene": (vp, [vp]), "rtcSetSceneFlags": (None, [vp, ctypes.c_int]),
            "rtcCommitScene": (None, [vp]), "rtcReleaseScene": (None, [vp]),
            "rtcNewGeometry": (vp, [vp, ctypes.c_int]),
            "rtcSetNewGeometryBuffer": (vp, [vp, ctypes.c_int, ctypes.c_uint, ctypes.c_int, sz, sz]),
            "rtcCommitGeometry": (None, [vp]), "rtcAttachGeometry": (ctypes.c_uint, [vp, vp]),
            "rtcReleaseGeometry": (None, [vp]), "rtcIntersect1": (None, [vp, vp, vp]),
        }
        for name, (res, args) in signatures.items():
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = res, args
        return cls(lib)


@functools.cache
def _embree() -> _Embree:
    """The library, loaded once per process."""
    return _Embree.load()


@numba.njit(nogil=True, cache=True)
def _cast(intersect, scene, origins, directions, prim, tfar):  # pragma: no cover - compiled by numba
    """Closest hit of each ray: origins and directions are (1 or N) x 3 float32 (one row broadcasts)."""
    raw = np.empty(_RAYHIT_WORDS + 4, dtype=np.uint32)
    start = ((16 - raw.ctypes.data % 16) % 16) // 4  # RTCRayHit is 16-byte aligned
    hit = raw[start:start + _RAYHIT_WORDS]
    word = hit.view(np.float32)
    n = prim.shape[0]
    o_step = 1 if origins.shape[0] > 1 else 0
    d_step = 1 if directions.shape[0] > 1 else 0
    for i in range(n):
        o, d = i * o_step, i * d_step
        word[0], word[1], word[2], word[3] = origins[o, 0], origins[o, 1], origins[o, 2], 0.0  # org, tnear
        word[4], word[5], word[6], word[7] = directions[d, 0], directions[d, 1], directions[d, 2], 0.0  # dir, time
        word[8] = np.float32(1e37)  # tfar (embreex's default distance)
        hit[9], hit[10], hit[11] = _INVALID, 0, 0  # mask, id, flags
        hit[17], hit[18], hit[19], hit[20] = _INVALID, _INVALID, _INVALID, _INVALID  # primID, geomID, instID
        intersect(scene, hit.ctypes.data, 0)
        p = hit[_PRIM]
        prim[i] = -1 if p == _INVALID else np.int32(p)
        tfar[i] = word[_TFAR]


@dataclass(frozen=True)
class Hits:
    """Closest hits of a batch of rays."""

    prim: np.ndarray  # (N,) int32 triangle index, -1 where the ray hits nothing
    tfar: np.ndarray  # (N,) float32 distance along the direction (in units of its length); 1e37 on a miss


class RayScene:
    """A static triangle mesh in an Embree 4 scene; `cast` may be called from several threads at once."""

    def __init__(self, triangles: np.ndarray) -> None:
        """`triangles`: N x 3 x 3 vertices (each triangle its own three, as embreex's TriangleMesh takes them)."""
        self._scene = self._device = None
        tri = np.ascontiguousarray(triangles, dtype=np.float32)
        if tri.ndim != 3 or tri.shape[1:] != (3, 3) or len(tri) == 0:
            raise ValueError(f"triangles must be a non-empty N x 3 x 3 array, got shape {tri.shape}")
        self._api = _embree()
        lib = self._api.lib
        self._device = lib.rtcNewDevice(None)
        if not self._device:
            raise RuntimeError("Embree could not create a device (rtcNewDevice returned NULL)")
        self._scene = lib.rtcNewScene(self._device)
        lib.rtcSetSceneFlags(self._scene, _SCENE_FLAG_ROBUST)
        geometry = lib.rtcNewGeometry(self._device, _GEOMETRY_TYPE_TRIANGLE)
        n = len(tri)
        vertices = lib.rtcSetNewGeometryBuffer(geometry, _BUFFER_TYPE_VERTEX, 0, _FORMAT_FLOAT3, 16, 3 * n)
        indices = lib.rtcSetNewGeometryBuffer(geometry, _BUFFER_TYPE_INDEX, 0, _FORMAT_UINT3, 12, n)
        if not vertices or not indices:
            raise MemoryError(f"Embree could not allocate the buffers of {n} triangles")
        v = np.ctypeslib.as_array((ctypes.c_float * (12 * n)).from_address(vertices)).reshape(3 * n, 4)
        v[:, :3] = tri.reshape(-1, 3)
        np.ctypeslib.as_array((ctypes.c_uint * (3 * n)).from_address(indices))[:] = np.arange(3 * n, dtype=np.uint32)
        lib.rtcCommitGeometry(geometry)
        lib.rtcAttachGeometry(self._scene, geometry)
        lib.rtcReleaseGeometry(geometry)
        lib.rtcCommitScene(self._scene)
        self.triangles = n

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> Hits:
        """Closest hit of each ray. `origins` and `directions`: N x 3, or one row (3 or 1 x 3) for all rays."""
        if self._scene is None:
            raise RuntimeError("RayScene.cast after close()")
        o = np.ascontiguousarray(np.asarray(origins, dtype=np.float32).reshape(-1, 3))
        d = np.ascontiguousarray(np.asarray(directions, dtype=np.float32).reshape(-1, 3))
        n = max(len(o), len(d))
        if len(o) not in (1, n) or len(d) not in (1, n):
            raise ValueError(f"origins ({len(o)}) and directions ({len(d)}) must have the same number of rows, "
                             "or one of them a single row")
        prim, tfar = np.empty(n, dtype=np.int32), np.empty(n, dtype=np.float32)
        if n:
            _cast(self._api.lib.rtcIntersect1, self._scene, o, d, prim, tfar)
        return Hits(prim, tfar)

    def close(self) -> None:
        """Release the scene and its device (idempotent)."""
        if self._scene is not None:
            self._api.lib.rtcReleaseScene(self._scene)
            self._api.lib.rtcReleaseDevice(self._device)
            self._scene = self._device = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass
