"""Peak resident memory of this process and of the agent's sandbox worker (Linux /proc; else what is known)."""

from __future__ import annotations

import resource
import sys
from pathlib import Path


def peak_rss_mb(pid: int | str = "self") -> float | None:
    """The peak resident set size (VmHWM) of a process in MiB; None when it cannot be read (gone, not Linux)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return round(int(line.split()[1]) / 1024, 1)
    except (OSError, ValueError, IndexError):
        pass
    if pid == "self":  # ru_maxrss: KiB on Linux, bytes on macOS
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return round(peak / (2**20 if sys.platform == "darwin" else 1024), 1)
    return None


def mission_peak_rss_mb(worker_pid: int | None) -> dict[str, float | None]:
    """Peak RSS of the mission's processes (MiB): this one, the sandbox worker, and their sum (an upper bound of
    the two together; the worker may have been replaced, then its figure is the current worker's)."""
    main = peak_rss_mb()
    worker = peak_rss_mb(worker_pid) if worker_pid is not None else None
    return {"main": main, "worker": worker, "total": round(sum(v for v in (main, worker) if v is not None), 1)}
