"""Plugin tools for the sandbox containment tests (tests/test_sandbox_attacks.py): tools that misbehave
the way a native extension can, which a program alone cannot. Loaded with
`ToolConfig(modules=["tests.sandbox_plugin_tools"])`."""

from __future__ import annotations

import os
import signal
import time

from tools.registry import tool


@tool
def stuck_in_c(seconds: float) -> int:
    """Block for `seconds` with SIGALRM masked, like a long C call that never lets the interpreter
    run a signal handler (the sandbox's soft timer cannot stop it); returns 0."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
    try:
        time.sleep(float(seconds))
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    return 0


@tool
def slow_then_fail(seconds: float) -> int:
    """Work for `seconds` (a busy loop: signal handlers run) and then reject the call (ValueError), like a
    slow tool that fails: the sandbox's timer lands inside it, and the program catches its ToolError."""
    end = time.perf_counter() + float(seconds)
    while time.perf_counter() < end:
        pass
    raise ValueError("slow_then_fail always fails")


@tool
def exit_process(status: int) -> int:
    """End the calling process at once with exit `status` (`os._exit`), like a native crash."""
    os._exit(int(status))


_HELD: list[bytearray] = []  # what `hold_memory` keeps, like a native extension that leaks


@tool
def hold_memory(mb: int) -> int:
    """Allocate `mb` MB and keep it for the life of the process (a leak no program can free); returns 0."""
    _HELD.append(bytearray(int(mb) * 2**20))
    return 0


@tool
def hang_up_then_exit(delay_s: float) -> int:
    """Close every socket of this process, linger `delay_s`, then exit with status 1: a worker that died
    while sending (its connection closes before the process is gone)."""
    for fd in os.listdir("/proc/self/fd"):
        try:
            if os.readlink(f"/proc/self/fd/{fd}").startswith("socket:"):
                os.close(int(fd))
        except OSError:
            pass
    time.sleep(float(delay_s))
    os._exit(1)


@tool
def os_probe(action: str) -> str:
    """A test-only hook into `os` from inside the worker: try `action` ("write:PATH", "socket", "unix_socket",
    "exec", "fork", "kill_parent", "raise_memory_limit") and return "allowed" or the error's type and errno."""
    import resource
    import socket

    what, _, arg = action.partition(":")
    try:
        if what == "write":
            with open(arg, "w") as fh:
                fh.write("escaped")
        elif what == "socket":
            socket.socket(socket.AF_INET, socket.SOCK_STREAM).close()
        elif what == "unix_socket":
            socket.socket(socket.AF_UNIX, socket.SOCK_STREAM).close()
        elif what == "exec":
            os.execv("/bin/true", ["true"])
        elif what == "fork":
            if os.fork() == 0:
                os._exit(0)
        elif what == "kill_parent":
            os.kill(os.getppid(), 0)  # signal 0: only asks whether it may
        elif what == "raise_memory_limit":
            resource.setrlimit(resource.RLIMIT_AS, (resource.RLIM_INFINITY, resource.RLIM_INFINITY))
        else:
            raise ValueError(f"unknown action {action!r}")
    except (OSError, ValueError) as exc:
        return f"{type(exc).__name__} {getattr(exc, 'errno', '')}".strip()
    return "allowed"
