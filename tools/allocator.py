"""glibc malloc settings for frame-sized arrays: freed blocks stay in the heap instead of going back to the kernel."""

from __future__ import annotations

import ctypes
import sys

#: mallopt's parameter numbers (glibc's malloc.h).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
#: Blocks up to this size come from the heap, not from a fresh mmap of their own.
MMAP_THRESHOLD_BYTES = 32 * 2**20
#: The heap gives memory back to the kernel only when this much at its top is free.
TRIM_THRESHOLD_BYTES = 64 * 2**20


def keep_freed_blocks() -> bool:
    """Make glibc's malloc keep freed blocks of up to 32 MB for reuse (and trim its heap only past 64 MB free);
    False where the C library is not glibc, which is then left as it is.

    By glibc's defaults each of CarNet's 2-12 MB activations at 320x240 is a fresh mmap that the kernel faults
    in and zeroes on every frame: 6,000 page faults and 16 ms of kernel time per forward pass, 35 -> 23 ms with
    these settings on 2 cores (issue 16, 2026-12-24). The settings are the process's: they last until it ends."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt  # the process's own symbols: no search (ctypes.util runs ldconfig)
    except (OSError, AttributeError):  # musl and others have no mallopt
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)) and bool(mallopt(_M_TRIM_THRESHOLD,
                                                                                   TRIM_THRESHOLD_BYTES))
