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
def exit_process(status: int) -> int:
    """End the calling process at once with exit `status` (`os._exit`), like a native crash."""
    os._exit(int(status))
