"""The sandbox worker process, `python -m reasoner.worker SOCKET` (started by `Sandbox`): build the tools, cap memory, serve.

It imports the built-in tool modules, connects back to the parent over an authenticated Unix socket
(the key comes in the environment), receives the tool configuration, builds and warms up the executor,
drops the current directory from its import path, caps its own address space (`RLIMIT_AS`: its size
after start-up plus the memory budget), gives up what it does not need (`reasoner.confine`), then
answers requests until told to stop or the parent goes away. A program never takes it down: every failure is sent back as an error.
Answers are pickled by `reasoner.wire` (allow-listed globals, bounded size). After a frame whose
programs left the worker's memory high, it asks the parent to replace it.
"""

from __future__ import annotations

import gc
import os
import pickle
import resource
import signal
import sys
import traceback
from collections import deque
from multiprocessing.connection import Client, Connection
from typing import Any

from mission.frame import Frame
from tools.registry import Registry

from . import wire
from .confine import confine
from .executor import ExecResult, Executor, error_message
from .framebuffer import PREFETCHED, FrameReader
from .program import ProgramError
from .sandbox_config import KEY_ENV, MAX_MESSAGE_CHARS, MAX_RESULT_BYTES, MAX_TRACE_BYTES, MEMORY_HIGH_FRACTION
from .sandbox_tools import build_executor


_PAGE = os.sysconf("SC_PAGE_SIZE")


def _vm_size_bytes() -> int:
    """This process's address-space size (what RLIMIT_AS counts), from /proc/self/statm."""
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[0]) * _PAGE


def _crash(exc: BaseException) -> ExecResult:
    return ExecResult(error=ProgramError("crash", type(exc).__name__, error_message(exc)))


def _send(conn: Connection, message: tuple[Any, ...], max_bytes: int) -> None:
    conn.send_bytes(wire.dumps(message, max_bytes))


def _send_result(conn: Connection, head: tuple[Any, ...], res: ExecResult, max_bytes: int) -> None:
    """Send a result; one that may not cross (odd objects, too large) or that the memory cap stops becomes an error."""
    try:
        _send(conn, (*head, res), max_bytes)
        return
    except MemoryError:
        gc.collect()
        error = ProgramError("memory", "MemoryError", "the program's result could not be sent back within the "
                             "memory budget")
    except (wire.WireError, TypeError, AttributeError, ValueError, RecursionError, pickle.PicklingError) as exc:
        error = ProgramError("return_type", type(exc).__name__,
                             f"the program's result cannot be sent back: {error_message(exc)}")
    _send(conn, (*head, ExecResult(error=error, seconds=res.seconds, prints=res.prints)), max_bytes)


def _without_cwd() -> None:
    """Drop the current directory from the import path (a name a program makes pickle look up stays unresolved)."""
    cwd = os.path.realpath(os.getcwd())
    sys.path[:] = [p for p in sys.path if p and os.path.realpath(p) != cwd]


class _Inbox:
    """The parent's requests, in order, with frames to prefetch taken as soon as they come: between two tool
    calls of the frame that runs (`Executor.between_tools`), so that the tools start on the next frame while
    this one's programs go on (`Executor.prefetch`), or else before the next request."""

    def __init__(self, conn: Connection, ex: Executor, reader: FrameReader) -> None:
        self.conn, self.ex, self.reader = conn, ex, reader
        self.early: deque[Any] = deque()  # requests read while looking for a prefetch
        self.prefetched: tuple[int, Frame] | None = None  # the last prefetch's number and frame

    def _prefetch(self, msg: Any) -> None:
        """Copy the frame out and let the tools start on it. Any failure only leaves work undone early: the
        frame's run reads it again (`frame`)."""
        self.prefetched = None
        try:
            frame = self.reader.read(msg[1])
            self.prefetched = (msg[2], frame)
            self.ex.prefetch(frame)
        except Exception:  # noqa: BLE001
            pass

    def frame(self, sent: Any) -> Frame:
        """The frame a "frame" request names: read from its slot, or prefetch n's copy for (PREFETCHED, n,
        message), read again from that message when the copy is missing."""
        if isinstance(sent, tuple) and sent[0] == PREFETCHED:
            _, n, sent = sent
            if self.prefetched is not None and self.prefetched[0] == n:
                return self.prefetched[1]
        return self.reader.read(sent)

    def between_tools(self) -> None:
        """Take a prefetch waiting on the connection (other requests wait for their turn)."""
        try:
            while not self.early and self.conn.poll(0):
                msg = self.conn.recv()
                if msg[0] == "prefetch":
                    self._prefetch(msg)
                else:
                    self.early.append(msg)
        except (EOFError, OSError):
            pass  # the parent is gone: the next `next()` finds out
        except Exception:  # noqa: BLE001 - never the running program's error; `next()` meets it again
            pass

    def next(self) -> Any:
        """The next request (EOFError when the parent is gone)."""
        while True:
            msg = self.early.popleft() if self.early else self.conn.recv()
            if msg[0] != "prefetch":
                return msg
            self._prefetch(msg)


def worker_main(conn: Connection) -> None:
    """The worker process: receive the tool configuration, build and warm up the toolkit, cap memory, serve."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business
    try:
        tools, resources, config, frames_fds = conn.recv()
        ex = build_executor(tools, resources, config)
        inbox = _Inbox(conn, ex, FrameReader(frames_fds))
        if ex.prefetching:
            ex.between_tools = inbox.between_tools
        ex.warm_up()  # start the tools' threads and pools before the cap
        _without_cwd()
        base = _vm_size_bytes()
        budget = int(config.memory_budget_mb * 2**20)
        resource.setrlimit(resource.RLIMIT_AS, (base + budget, base + budget))  # the hard limit too: never raised
        confinement = confine(config.confine)
        max_bytes = MAX_TRACE_BYTES if config.trace else MAX_RESULT_BYTES
    except BaseException as exc:  # noqa: BLE001
        _send(conn, ("failed", f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=5)}"[:MAX_MESSAGE_CHARS * 8]),
              MAX_RESULT_BYTES)
        return
    _send(conn, ("ready", (os.getpid(), confinement, ex.rewindable, ex.prefetching)), max_bytes)
    last: Frame | None = None
    before: tuple[object, Frame | None] | None = None  # the tool state from before a frame sent ahead
    while True:
        try:
            msg = inbox.next()
        except EOFError:
            return
        op = msg[0]
        if op == "stop":
            os._exit(0)  # nothing to flush: skip the interpreter's (and torch's) seconds-long teardown
        if op == "load":
            loaded = {}
            for k, p in msg[1].items():
                try:
                    loaded[k] = ex.load(k, p)
                except Exception as exc:  # noqa: BLE001 - a program must never take the worker down
                    loaded[k] = ProgramError("crash", type(exc).__name__, error_message(exc))
            _send(conn, ("loaded", loaded), max_bytes)
        elif op == "frame":
            _, sent, jobs, ahead = msg
            before = (ex.snapshot(), last) if ahead else None
            if sent is None:  # more jobs on the last frame: its tool results are reused
                frame = last
            else:
                frame = inbox.frame(sent)
                ex.begin_frame(frame)
                last = frame
            for i, (key, query) in enumerate(jobs):
                try:
                    res = ex.run(key, frame, query)
                except Exception as exc:  # noqa: BLE001
                    res = _crash(exc)
                _send_result(conn, ("result", i), res, max_bytes)
            _send(conn, ("done", _memory_left_high(base, budget)), max_bytes)
        elif op == "trial":
            try:
                res = ex.trial(msg[1], msg[2])
            except Exception as exc:  # noqa: BLE001
                res = _crash(exc)
            _send_result(conn, ("trial",), res, max_bytes)
        elif op == "reset":
            ex.reset()
            _send(conn, ("reset", None), max_bytes)
        elif op == "rewind":  # undo the frame sent ahead: its tool state changes never happened
            if before is not None:
                ex.restore(before[0])
                last, before = before[1], None
            _send(conn, ("rewound", None), max_bytes)


def _memory_left_high(base: int, budget: int) -> str | None:
    """Why this worker should be replaced after a frame (its memory stayed high), or None."""
    grown = _vm_size_bytes() - base
    if grown <= MEMORY_HIGH_FRACTION * budget:
        return None
    gc.collect()
    grown = _vm_size_bytes() - base
    if grown <= MEMORY_HIGH_FRACTION * budget:
        return None
    return (f"the worker's memory stayed {grown / 2**20:.0f} MB above its start after the frame "
            f"(more than {MEMORY_HIGH_FRACTION:.0%} of the {budget / 2**20:.0f} MB budget)")


def main() -> None:
    """Import the built-in tool modules, connect to the parent's socket (argv[1]) with the key from the
    environment, then serve. The imports (torch among them) are most of a start, and they need no
    configuration: done first, they overlap whatever the parent does before its first request."""
    key = bytes.fromhex(os.environ.pop(KEY_ENV))
    try:
        Registry.discover()
        # the default (neural) backends load CarNet's runtime, and torch, only when made: here, before connecting
        import tools.carnet.runtime  # noqa: F401
    except Exception:  # noqa: BLE001 - it fails again in build_executor, which sends the parent why
        pass
    worker_main(Client(sys.argv[1], family="AF_UNIX", authkey=key))


if __name__ == "__main__":
    main()
