"""Frames to the sandbox worker through a shared memory file, not the pipe.

The parent writes the frame's arrays into the map and sends only their layout and the frame's
small fields; the worker copies them out into read-only arrays. About 0.1 ms for a 320x240 frame
instead of pickling ~0.8 MB through a socket. The file has no name (a memfd, or a temporary file
unlinked at once): the worker inherits its descriptor, and nothing is left behind however the
parent ends, even when it is killed.
"""

from __future__ import annotations

import mmap
import os
import tempfile
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mission.frame import Frame

_ARRAYS = ("rgb", "depth", "seg")


@dataclass(frozen=True)
class FrameMessage:
    """A frame without its arrays, plus where they lie in the map: (name, shape, dtype, offset)."""

    frame: Frame
    layout: tuple[tuple[str, tuple[int, ...], str, int], ...]
    size: int


def readonly(frame: Frame) -> Frame:
    """The frame with read-only views of its arrays (programs must not change what other programs see)."""
    views: dict[str, Any] = {}
    for name in _ARRAYS:
        a = getattr(frame, name)
        if a is not None:
            v = a.view()
            v.flags.writeable = False
            views[name] = v
    return replace(frame, **views)


class FrameWriter:
    """The parent's side: one growing mapped file, rewritten for each frame."""

    def __init__(self) -> None:
        if hasattr(os, "memfd_create"):
            self._fd = os.memfd_create("neusis-frame-buffer", os.MFD_CLOEXEC)
        else:
            base = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
            self._fd, name = tempfile.mkstemp(prefix="neusis-frame-", dir=base)
            os.unlink(name)
        self._size = 0
        self._map: mmap.mmap | None = None

    @property
    def fd(self) -> int:
        """The descriptor a worker inherits (`subprocess.Popen(pass_fds=...)`) and reads frames from."""
        return self._fd

    def _grow(self, size: int) -> None:
        if size > self._size:
            if self._map is not None:
                self._map.close()
            os.ftruncate(self._fd, size)
            self._map = mmap.mmap(self._fd, size)
            self._size = size

    def write(self, frame: Frame) -> FrameMessage:
        """Copy the frame's arrays into the map; the message to send instead of the frame."""
        layout = []
        offset = 0
        arrays = {n: getattr(frame, n) for n in _ARRAYS if getattr(frame, n) is not None}
        for n, a in arrays.items():
            layout.append((n, tuple(a.shape), a.dtype.str, offset))
            offset += (a.nbytes + 63) // 64 * 64
        self._grow(max(offset, 64))
        assert self._map is not None
        for (n, shape, dtype, off) in layout:
            a = np.ascontiguousarray(arrays[n])
            np.frombuffer(self._map, dtype=np.uint8, count=a.nbytes, offset=off)[:] = a.reshape(-1).view(np.uint8)
        stub = np.zeros((0, 0), dtype=np.float32)
        light = object.__new__(Frame)  # the frame's small fields; the arrays travel in the map
        for k, v in frame.__dict__.items():
            object.__setattr__(light, k, stub if k in arrays else v)
        return FrameMessage(light, tuple(layout), offset)

    def close(self) -> None:
        if self._map is not None:
            self._map.close()
            self._map = None
        try:
            os.close(self._fd)
        except OSError:
            pass


class FrameReader:
    """The worker's side: maps the parent's file (an inherited descriptor) and rebuilds frames (copies, read-only)."""

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._map: mmap.mmap | None = None
        self._size = 0

    def read(self, msg: FrameMessage) -> Frame:
        if msg.size > self._size:
            if self._map is not None:
                self._map.close()
            self._map = mmap.mmap(self._fd, msg.size, prot=mmap.PROT_READ)
            self._size = msg.size
        assert self._map is not None
        arrays = {}
        for name, shape, dtype, off in msg.layout:
            dt = np.dtype(dtype)
            count = int(np.prod(shape))
            arrays[name] = np.frombuffer(self._map, dtype=dt, count=count, offset=off).reshape(shape).copy()
        return readonly(replace(msg.frame, **arrays))
