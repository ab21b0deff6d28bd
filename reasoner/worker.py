"""The sandbox worker process, `python -m reasoner.worker SOCKET` (started by `Sandbox`): build the tools, cap memory, serve.

It connects back to the parent over an authenticated Unix socket (the key comes in the environment),
receives the tool configuration, builds and warms up the executor, caps its own address space
(`RLIMIT_AS`: its size after start-up plus the memory budget), then answers requests until told to
stop or the parent goes away. A program never takes it down: every failure is sent back as an error.
"""

from __future__ import annotations

import os
import pickle
import resource
import signal
import sys
import traceback
from multiprocessing.connection import Client, Connection
from typing import Any

from mission.frame import Frame

from .executor import ExecResult, error_message
from .framebuffer import FrameReader
from .program import ProgramError
from .sandbox_config import KEY_ENV
from .sandbox_tools import build_executor


def _vm_size_bytes() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def _crash(exc: BaseException) -> ExecResult:
    return ExecResult(error=ProgramError("crash", type(exc).__name__, error_message(exc)))


def _send_result(conn: Connection, head: tuple[Any, ...], res: ExecResult) -> None:
    """Send a result; one that cannot be pickled (a program put odd objects in it) becomes an error."""
    try:
        conn.send((*head, res))
    except (TypeError, AttributeError, ValueError, RecursionError, pickle.PicklingError) as exc:
        conn.send((*head, ExecResult(error=ProgramError("return_type", type(exc).__name__,
                                                        f"the program's result cannot be sent back: {error_message(exc)}"),
                                     seconds=res.seconds, prints=res.prints)))


def worker_main(conn: Connection) -> None:
    """The worker process: receive the tool configuration, build and warm up the toolkit, cap memory, serve."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business
    reader: FrameReader | None = None
    try:
        tools, resources, config, frames_path = conn.recv()
        ex = build_executor(tools, resources, config)
        ex.warm_up()  # start the tools' threads and pools before the cap
        limit = _vm_size_bytes() + int(config.memory_budget_mb * 2**20)
        resource.setrlimit(resource.RLIMIT_AS, (limit, resource.getrlimit(resource.RLIMIT_AS)[1]))
    except BaseException as exc:  # noqa: BLE001
        conn.send(("failed", f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=5)}"))
        return
    conn.send(("ready", os.getpid()))
    last: Frame | None = None
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        op = msg[0]
        if op == "stop":
            return
        if op == "load":
            loaded = {}
            for k, p in msg[1].items():
                try:
                    loaded[k] = ex.load(k, p)
                except Exception as exc:  # noqa: BLE001 - a program must never take the worker down
                    loaded[k] = ProgramError("crash", type(exc).__name__, error_message(exc))
            conn.send(("loaded", loaded))
        elif op == "frame":
            _, sent, jobs = msg
            if sent is None:  # more jobs on the last frame: its tool results are reused
                frame = last
            else:
                if reader is None:
                    reader = FrameReader(frames_path)
                frame = reader.read(sent)
                ex.begin_frame(frame)
                last = frame
            for i, (key, query) in enumerate(jobs):
                try:
                    res = ex.run(key, frame, query)
                except Exception as exc:  # noqa: BLE001
                    res = _crash(exc)
                _send_result(conn, ("result", i), res)
            conn.send(("done", None))
        elif op == "trial":
            try:
                res = ex.trial(msg[1], msg[2])
            except Exception as exc:  # noqa: BLE001
                res = _crash(exc)
            _send_result(conn, ("trial",), res)
        elif op == "reset":
            ex.reset()
            conn.send(("reset", None))


def main() -> None:
    """Connect to the parent's socket (argv[1]) with the key from the environment, then serve."""
    key = bytes.fromhex(os.environ.pop(KEY_ENV))
    worker_main(Client(sys.argv[1], family="AF_UNIX", authkey=key))


if __name__ == "__main__":
    main()
