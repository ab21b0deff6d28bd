"""CPU time of every thread of a command's process tree (Linux /proc), to see which threads keep the cores busy.

    .venv/bin/python benchmarks/thread_cpu.py [--out FILE] -- .venv/bin/neusis run --seed 50003 --config CONFIG --out DIR

Samples /proc/PID/task/TID/stat of the command and its descendants every 0.2 s and keeps each thread's
last user and system time (`neusis.process_usage.cpu_seconds`), so a thread that ends between samples
loses at most its last 0.2 s. Prints the wall time, the CPU time of all threads (and its part in the
kernel), their ratio (cores busy on average) and each thread's CPU time, per process (the mission's main
process and the sandbox worker, `python -m reasoner.worker`), a thread's kernel seconds after its "/".
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from neusis.process_usage import cpu_seconds
from neusis.provenance import recorded

def _tree(pid: int) -> list[int]:
    """The process and its descendants (those alive now)."""
    out = [pid]
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/children") as fh:
                for child in fh.read().split():
                    out += _tree(int(child))
    except (FileNotFoundError, ProcessLookupError):
        pass
    return out


def _sample(pids: list[int], last: dict[tuple[int, int], tuple[str, float, float]]) -> None:
    for pid in pids:
        try:
            with open(f"/proc/{pid}/cmdline") as fh:
                cmd = fh.read().replace("\0", " ").strip()
            for tid in os.listdir(f"/proc/{pid}/task"):
                cpu = cpu_seconds(pid, int(tid))
                if cpu is not None:  # None: the thread ended since the listing
                    last[(pid, int(tid))] = (cmd, *cpu)
        except (FileNotFoundError, ProcessLookupError, ValueError):
            continue


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, help="also write what is printed to this results file, with date, machine and command")
    ap.add_argument("command", nargs=argparse.REMAINDER, help="the command to run (after --)")
    args = ap.parse_args()
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        ap.error("no command given (put it after --)")
    last: dict[tuple[int, int], tuple[str, float, float]] = {}
    t0 = time.perf_counter()
    proc = subprocess.Popen(command)
    while proc.poll() is None:
        _sample(_tree(proc.pid), last)
        time.sleep(0.2)
    wall = time.perf_counter() - t0
    with recorded(args.out, "CPU time per thread"):
        total = sum(user + system for _, user, system in last.values())
        kernel = sum(system for _, _, system in last.values())
        print(f"command: {' '.join(command)} (exit {proc.returncode})")
        print(f"wall {wall:.1f} s, CPU {total:.1f} s over all threads ({kernel:.1f} s of it in the kernel): "
              f"{total / wall:.2f} cores busy on average")
        by_process: dict[int, list[tuple[float, float, int]]] = {}
        names: dict[int, str] = {}
        for (pid, tid), (cmd, user, system) in last.items():
            by_process.setdefault(pid, []).append((user + system, system, tid))
            names[pid] = cmd
        for pid, threads in sorted(by_process.items(), key=lambda kv: -sum(c for c, _, _ in kv[1])):
            busy = sorted((t for t in threads if t[0] >= 0.05), reverse=True)
            print(f"process {pid} ({names[pid][:70]}): {sum(c for c, _, _ in threads):.1f} s "
                  f"({sum(k for _, k, _ in threads):.1f} s kernel); threads: "
                  + ", ".join(f"{'main' if tid == pid else tid} {cpu:.1f}/{k:.1f} s" for cpu, k, tid in busy))
    sys.exit(proc.returncode)


if __name__ == "__main__":
    main()
