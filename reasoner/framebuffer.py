"""Frames to the sandbox worker through shared memory files, not the pipe.

The parent writes the frame's arrays into a map and sends only their layout and the frame's
small fields; the worker copies them out into read-only arrays. About 0.1 ms for a 320x240 frame
instead of pickling ~0.8 MB through a socket. The files have no name (memfds, or temporary files
unlinked at once): the worker inherits their descriptors, and nothing is left behind however the
parent ends, even when it is killed. There are `SLOTS` of them: frames sent to be run go through
slot 0, frames sent early for the tools to prefetch through slots 1 and 2 in turn; `WorkerProcess`
writes a prefetch slot again only once the worker's answer to a later frame shows it read the last one.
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

#: Shared memory files per worker: one for frames to run, two for frames to prefetch (used in turn).
SLOTS = 3
#: Marks a frame to run that went to the worker as a prefetch: (PREFETCHED, n, prefetch n's message)
#: (`WorkerProcess.prefetch`).
PREFETCHED = "prefetched"


@dataclass(frozen=True)
class FrameMessage:
    """A frame without its arrays, plus where they lie in the map: (name, shape, dtype, offset)."""

    frame: Frame
    layout: tuple[tuple[str, tuple[int, ...], str, int], ...]
    size: int
    slot: int = 0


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


class _Region:
    """One growing mapped file without a name, rewritten for each frame sent through it."""

    def __init__(self) -> None:
        if hasattr(os, "memfd_create"):
            self.fd = os.memfd_create("neusis-frame-buffer", os.MFD_CLOEXEC)
        else:
            base = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
            self.fd, name = tempfile.mkstemp(prefix="neusis-frame-", dir=base)
            os.unlink(name)
        self.size = 0
        self.map: mmap.mmap | None = None

    def grow(self, size: int) -> mmap.mmap:
        if size > self.size or self.map is None:
            if self.map is not None:
                self.map.close()
            os.ftruncate(self.fd, size)
            self.map = mmap.mmap(self.fd, size)
            self.size = size
        return self.map

    def close(self) -> None:
        if self.map is not None:
            self.map.close()
            self.map = None
        try:
            os.close(self.fd)
        except OSError:
            pass


class FrameWriter:
    """The parent's side: `SLOTS` shared memory files."""

    def __init__(self) -> None:
        self._regions = [_Region() for _ in range(SLOTS)]

    @property
    def fds(self) -> tuple[int, ...]:
        """The descriptors a worker inherits (`subprocess.Popen(pass_fds=...)`) and reads frames from, by slot."""
        return tuple(r.fd for r in self._regions)

    def write(self, frame: Frame, slot: int = 0) -> FrameMessage:
        """Copy the frame's arrays into the slot's map; the message to send instead of the frame."""
        layout = []
        offset = 0
        arrays = {n: getattr(frame, n) for n in _ARRAYS if getattr(frame, n) is not None}
        for n, a in arrays.items():
            layout.append((n, tuple(a.shape), a.dtype.str, offset))
            offset += (a.nbytes + 63) // 64 * 64
        buf = self._regions[slot].grow(max(offset, 64))
        for (n, shape, dtype, off) in layout:
            a = np.ascontiguousarray(arrays[n])
            np.frombuffer(buf, dtype=np.uint8, count=a.nbytes, offset=off)[:] = a.reshape(-1).view(np.uint8)
        stub = np.zeros((0, 0), dtype=np.float32)
        light = object.__new__(Frame)  # the frame's small fields; the arrays travel in the map
        for k, v in frame.__dict__.items():
            object.__setattr__(light, k, stub if k in arrays else v)
        return FrameMessage(light, tuple(layout), offset, slot)

    def close(self) -> None:
        for r in self._regions:
            r.close()


class FrameReader:
    """The worker's side: maps the parent's files (inherited descriptors, by slot) and rebuilds frames
    (copies, read-only)."""

    def __init__(self, fds: tuple[int, ...]) -> None:
        self._fds = fds
        self._maps: dict[int, mmap.mmap] = {}

    def read(self, msg: FrameMessage) -> Frame:
        m = self._maps.get(msg.slot)
        if m is None or msg.size > len(m):
            if m is not None:
                m.close()
            m = self._maps[msg.slot] = mmap.mmap(self._fds[msg.slot], max(msg.size, 64), prot=mmap.PROT_READ)
        arrays = {}
        for name, shape, dtype, off in msg.layout:
            dt = np.dtype(dtype)
            count = int(np.prod(shape))
            arrays[name] = np.frombuffer(m, dtype=dt, count=count, offset=off).reshape(shape).copy()
        return readonly(replace(msg.frame, **arrays))
