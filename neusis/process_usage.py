"""What the mission's processes used: peak resident memory and CPU time, of this process and of the agent's
sandbox worker (Linux /proc; else what is known)."""

from __future__ import annotations

import os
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


def cpu_seconds(pid: int | str = "self", tid: int | None = None) -> tuple[float, float] | None:
    """(user, kernel) CPU seconds so far of a process's threads, or of its thread `tid`; None when it cannot be
    read (gone, not Linux)."""
    stat = f"/proc/{pid}/stat" if tid is None else f"/proc/{pid}/task/{tid}/stat"
    try:
        fields = Path(stat).read_text().rsplit(")", 1)[1].split()
        tick = os.sysconf("SC_CLK_TCK")
        return int(fields[11]) / tick, int(fields[12]) / tick
    except (OSError, ValueError, IndexError):
        pass
    if pid == "self" and tid is None:
        u = resource.getrusage(resource.RUSAGE_SELF)
        return u.ru_utime, u.ru_stime
    return None


def mission_cpu_s(worker_pid: int | None, since: tuple[float, float] | None = None) -> dict[str, float | None]:
    """CPU seconds of the mission's processes: this one since `since` (its `cpu_seconds()` as the mission began:
    a process may run other work, and missions, before) and the sandbox worker (started for the mission), user
    + kernel, their sum, and the kernel's part of the sum (a spinning thread pool shows there); a replaced
    worker's time is lost."""
    main = cpu_seconds()
    if main is not None and since is not None:
        main = (main[0] - since[0], main[1] - since[1])
    worker = cpu_seconds(worker_pid) if worker_pid is not None else None
    known = [v for v in (main, worker) if v is not None]
    return {"main": round(sum(main), 2) if main else None, "worker": round(sum(worker), 2) if worker else None,
            "total": round(sum(sum(v) for v in known), 2), "kernel": round(sum(v[1] for v in known), 2)}
