"""The sandbox worker seen from the parent: started on demand, asked over a socket, killed and restarted when it fails.

A worker is started at the first request, or ahead of it (`WorkerLaunch`, which the mission runner
starts before the environment's reset), over an authenticated Unix socket (not a `multiprocessing`
spawn, which re-imports the caller's `__main__`), with `python -P` (the current directory is not put
on its import path). It is killed when it overruns a request by the config's `hard_timeout_s` and
restarted, with the programs loaded so far, at the next request; a worker that died between
requests, or that asked to be replaced after a frame (its memory stayed high), is restarted too.
Each kill, death or replacement counts in `restarts`, with its reason in `restart_reasons`. Answers
are read with `reasoner.wire.loads` (allow-listed globals only, bounded size).
"""

from __future__ import annotations

import logging
import os
import pickle
import secrets
import signal
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, Listener
from typing import Any

from mission.frame import Frame
from tools.toolkit import ToolConfig, ToolResources

from . import wire
from .confine import Confinement
from .executor import ExecResult
from .framebuffer import PREFETCHED, SLOTS, FrameMessage, FrameWriter
from .program import EOIQuery, Program, ProgramError
from .sandbox_config import (KEY_ENV, KILL_WAIT_S, MAX_RESULT_BYTES, MAX_TRACE_BYTES, RELOAD_TIMEOUT_S,
                             RESET_TIMEOUT_S, STOP_GRACE_S, TRIAL_STEPS, WIRE_SLACK_BYTES, WORKER_START_TIMEOUT_S,
                             SandboxConfig)

log = logging.getLogger("neusis.sandbox")

#: The worker's module, run as `python -m` (not imported here: runpy would then execute it twice).
WORKER_MODULE = f"{__package__}.worker"

#: Thread-pool settings of the worker's libraries (the caller's environment overrides them). Idle threads must
#: not spin on the cores the simulator renders with: OpenMP (torch) waits passively, and OpenCV runs in the
#: calling thread, since its pool's idle threads wait in a sched_yield loop; on the default 300 s mission that
#: loop cost the worker 22 of its 61 s of CPU, 14 s of them in the kernel (issue 16, 2026-12-22). (CarNet's
#: runtime sets the allocator itself: `tools.allocator`.)
WORKER_THREAD_ENV = {"OMP_WAIT_POLICY": "PASSIVE", "OPENCV_FOR_THREADS_NUM": "1"}


class SandboxError(RuntimeError):
    """The sandbox itself failed (the worker could not start, or died)."""


class WorkerLaunch:
    """A worker process started ahead of its first request: its interpreter and the tool modules load (the
    worker imports them before it connects) while the caller does other work, e.g. resets the environment.
    `WorkerProcess` adopts it at its first start (`connect`); `close()` ends one that was never adopted."""

    def __init__(self, frames: FrameWriter | None = None) -> None:
        key = secrets.token_bytes(16)
        self._tmp = tempfile.TemporaryDirectory(prefix="neusis-sandbox-")
        self.socket_dir = self._tmp.name  # holds the socket until the worker connects or the launch is closed
        address = os.path.join(self.socket_dir, "socket")
        self._listener: Listener | None = Listener(address, family="AF_UNIX", authkey=key)
        self.frames = frames if frames is not None else FrameWriter()
        # the worker imports what this process can (plugin tool modules included)
        path = os.pathsep.join(p for p in sys.path if p)
        env = {**WORKER_THREAD_ENV, **os.environ, KEY_ENV: key.hex(), "PYTHONPATH": path}
        self.proc: subprocess.Popen[bytes] = subprocess.Popen(
            [sys.executable, "-P", "-m", WORKER_MODULE, address], env=env, stdin=subprocess.DEVNULL,
            pass_fds=self.frames.fds)

    def connect(self) -> Connection:
        """Wait for the worker to connect (`SandboxError` after WORKER_START_TIMEOUT_S); the socket file goes."""
        assert self._listener is not None, "a launch connects once"
        self._listener._listener._socket.settimeout(WORKER_START_TIMEOUT_S)  # type: ignore[attr-defined]
        try:
            return self._listener.accept()
        except OSError:
            raise SandboxError(f"the sandbox worker did not connect within {WORKER_START_TIMEOUT_S:g} s") from None
        finally:
            self._release()

    def _release(self) -> None:
        if self._listener is not None:
            self._listener.close()
            self._listener = None
            self._tmp.cleanup()

    def close(self) -> None:
        """End a worker that was never adopted (its frame buffer too)."""
        if self._listener is None:
            return
        self._release()
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(KILL_WAIT_S)
        self.frames.close()


@dataclass(frozen=True)
class _SentAhead:
    """A frame and its jobs sent to the worker (`conn`) before the caller asked for their results."""

    frame: Frame
    jobs: tuple[tuple[str, EOIQuery], ...]
    conn: Connection


class WorkerProcess:
    """One worker process at a time, serving load, trial, reset and frame requests; see the module docstring."""

    def __init__(self, tools: ToolConfig, resources: ToolResources, config: SandboxConfig,
                 launch: "WorkerLaunch | None" = None) -> None:
        self.tools = tools
        self.resources = resources
        self.config = config
        self.programs: dict[str, Program] = {}  # loaded into every new worker
        self.restarts = 0
        self.restart_reasons: list[str] = []
        self.confinement: Confinement | None = None  # what the current worker gave up (see reasoner.confine)
        self._proc: subprocess.Popen[bytes] | None = None
        self._conn: Connection | None = None
        self._frames: FrameWriter | None = None
        self._holds_frame = False  # the worker holds the last frame sent (for same_frame runs)
        self._busy = False  # a request was sent and its answer not yet read (an interrupt left it so)
        self._launch = launch  # a worker started ahead, adopted by the first start
        self._ahead: _SentAhead | None = None  # a frame sent ahead (run_ahead) whose results are not read yet
        self.rewindable = False  # the current worker can save and put back its tools' state (run_ahead)
        self.prefetching = False  # the current worker's tools can start on a frame early (prefetch)
        self.frames_ahead = 0  # frames sent ahead, and how many of them were undone
        self.frames_discarded = 0
        self._prefetched: tuple[Frame, Connection, int, FrameMessage] | None = None  # the last prefetch sent
        self._prefetch_seq = 0  # prefetches sent; prefetch n goes through frame-buffer slot 1 + n % 2
        self._covers = 0  # the last prefetch sent before the frame now in flight (its answer confirms it read)
        self._confirmed = 0  # every prefetch up to this one has been read by the worker (its slot is free)
        self.frames_prefetched = 0  # frames run from a prefetch

    # ------------------------------------------------------------------------------ lifecycle
    def _start(self) -> None:
        launch, self._launch = self._launch, None
        if launch is None:
            launch = WorkerLaunch(self._frames)
        self._frames = launch.frames
        self._proc = launch.proc
        try:
            parent = launch.connect()
        except SandboxError:
            self._kill()
            raise
        self._conn = parent
        parent.send((self.tools, self.resources, self.config, self._frames.fds))
        if not parent.poll(WORKER_START_TIMEOUT_S):
            self._kill()
            raise SandboxError(f"the sandbox worker did not start within {WORKER_START_TIMEOUT_S:g} s")
        try:
            status, info = self._recv(parent)
        except EOFError:
            self._kill()
            raise SandboxError("the sandbox worker died while starting") from None
        if status != "ready":
            self._kill()
            raise SandboxError(f"the sandbox worker could not build the tools: {info}")
        self.confinement, self.rewindable, self.prefetching = info[1], info[2], info[3]
        self._prefetched, self._confirmed = None, self._prefetch_seq  # a new worker has read nothing: all free
        if self.programs:
            self._request(("load", dict(self.programs)), RELOAD_TIMEOUT_S)

    def _alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def _kill(self) -> None:
        self._holds_frame = self._busy = False
        if self._alive():
            assert self._proc is not None
            self._proc.kill()
            self._proc.wait(KILL_WAIT_S)
        if self._conn is not None:
            self._conn.close()
        self._proc, self._conn = None, None

    def _exit_reason(self) -> str:
        """How the worker ended, once it has (waiting up to KILL_WAIT_S for it to be reaped)."""
        if self._proc is None:
            return "it is gone"
        try:
            code = self._proc.wait(KILL_WAIT_S)
        except subprocess.TimeoutExpired:
            return "it closed its connection"
        if code < 0:
            name = signal.Signals(-code).name
            return f"killed by {name}" + (" (the system's out-of-memory killer?)" if name == "SIGKILL" else "")
        return f"it exited with status {code}"

    def _lost(self, reason: str = "") -> None:
        """Kill the worker after a failed request; the next request starts a new one."""
        self._kill()
        self.restarts += 1
        self.restart_reasons.append(reason or "the worker failed a request")

    def _recv(self, conn: Connection) -> Any:
        """One answer from the worker, through the wire's allow-list; EOFError when it is gone or misbehaves."""
        try:
            data = conn.recv_bytes(MAX_TRACE_BYTES if self.config.trace else MAX_RESULT_BYTES + WIRE_SLACK_BYTES)
        except OSError as exc:  # an answer over the limit: the worker did not check it, so it is not trusted
            raise EOFError(f"the worker's answer was refused: {exc}") from None
        try:
            return wire.loads(data)
        except (wire.WireError, pickle.UnpicklingError, EOFError, AttributeError, TypeError, ValueError) as exc:
            raise EOFError(f"the worker's answer was refused: {exc}") from None

    def _ensure(self) -> Connection:
        if self._conn is None or not self._alive():
            if self._conn is not None:  # died between calls (OOM killer, an outside kill)
                self._lost()
            self._start()
        assert self._conn is not None
        return self._conn

    def _request(self, msg: tuple[Any, ...], timeout_s: float) -> Any:
        if self._ahead is not None:  # its answers come first
            self.discard()
        conn = self._ensure()
        self._busy = True
        try:
            conn.send(msg)
        except OSError:
            self._lost()
            raise SandboxError("the sandbox worker died") from None
        if not conn.poll(timeout_s):
            self._lost(f"no answer within {timeout_s:g} s")
            raise TimeoutError(f"the sandbox worker did not answer within {timeout_s:g} s")
        try:
            answer = self._recv(conn)[1]
            self._busy = False
            return answer
        except EOFError:
            reason = self._exit_reason()
            self._lost(f"died: {reason}")
            raise SandboxError(f"the sandbox worker died ({reason})") from None

    def close(self) -> None:
        """Stop the worker: at once when a request was interrupted (it would finish that first), else asked."""
        if self._conn is not None and not self._busy:
            try:
                self._conn.send(("stop",))
            except (OSError, ValueError):
                pass
            if self._proc is not None:
                try:
                    self._proc.wait(STOP_GRACE_S)
                except subprocess.TimeoutExpired:
                    pass
        self._kill()
        if self._launch is not None:
            self._launch.close()
            self._launch = None
        if self._frames is not None:
            self._frames.close()
            self._frames = None

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    # ------------------------------------------------------------------------------- requests
    @property
    def _run_limit_s(self) -> float:
        """How long one program run (or load) may take before the worker is killed."""
        return self.config.time_budget_ms / 1000 + self.config.hard_timeout_s

    def load(self, programs: dict[str, Program]) -> dict[str, ProgramError | None]:
        """Load programs one at a time (a program that hangs at load is the one named); the error of each."""
        out: dict[str, ProgramError | None] = {}
        limit = self._run_limit_s
        for k, p in programs.items():
            try:
                out[k] = self._request(("load", {k: p}), limit)[k]
            except TimeoutError:
                out[k] = ProgramError("timeout", "WorkerKilled", f"loading the program did not finish within "
                                      f"{limit:g} s; the worker was restarted")
            except SandboxError as exc:
                out[k] = ProgramError("crash", "WorkerDied", str(exc))
            if out[k] is None:
                self.programs[k] = p
        return out

    def trial(self, program: Program, query: EOIQuery) -> ExecResult:
        """A trial run in the worker; a worker that had to be killed or died gives an error result."""
        limit = TRIAL_STEPS * self.config.time_budget_ms / 1000 + self.config.hard_timeout_s
        try:
            return self._request(("trial", program, query), limit)
        except (TimeoutError, SandboxError) as exc:
            return ExecResult(error=ProgramError("timeout" if isinstance(exc, TimeoutError) else "crash",
                                                 type(exc).__name__, f"{exc}; the worker was restarted"))

    def reset(self) -> None:
        """Forget per-mission tool state in the worker, if one runs."""
        if self._conn is not None:
            self._request(("reset",), RESET_TIMEOUT_S)

    def _answer(self, conn: Connection, limit_s: float) -> tuple[str | None, Any, list[Any]]:
        """The worker's next answer to a frame: ("result", job index, [result]), ("done", a reason to replace
        it or None, []), ("gone", None, []) when it died or misbehaved, or (None, None, []) after `limit_s`."""
        answered = conn.poll(limit_s)  # True also when the worker closed the connection (died)
        try:
            kind, info, *rest = self._recv(conn) if answered else (None, None)
        except EOFError:
            return "gone", None, []
        return kind, info, rest

    def _frame_done(self, replace_reason: str | None) -> bool:
        """The worker finished a frame; it is replaced if it asked to be (its memory stayed high). Whether it stays."""
        self._busy = False
        self._confirmed = max(self._confirmed, self._covers)  # it read every prefetch sent before that frame
        if replace_reason is None:
            return True
        log.warning("replacing the sandbox worker: %s", replace_reason)
        self._lost(f"replaced after a frame: {replace_reason}")
        return False

    def prefetch(self, frame: Frame) -> bool:
        """Send a frame that the caller will run next (`run_ahead` or `run_frame`) so that the worker's tools
        start their work on it (`Toolkit.prefetch`) while the worker still runs the frame before: the worker
        takes it between two tool calls. No answer comes back, and nothing a program sees changes. False,
        and nothing sent, when `SandboxConfig.prefetch` is off, no worker is running yet or its tools have
        no use for a frame early (`Toolkit.prefetching`)."""
        conn = self._conn
        seq = self._prefetch_seq + 1
        if not self.can_prefetch or conn is None or self._confirmed < seq - (SLOTS - 1):
            return False  # (the last: the slot's previous prefetch may not be read yet; never in the loop's order)
        assert self._frames is not None
        try:
            msg = self._frames.write(frame, 1 + seq % (SLOTS - 1))
            conn.send(("prefetch", msg, seq))
        except OSError:
            return False  # the next request finds the worker gone
        self._prefetch_seq = seq
        self._prefetched = (frame, conn, seq, msg)
        return True

    @property
    def can_prefetch(self) -> bool:
        """Whether a worker runs and its tools can start on a frame early (see `prefetch`)."""
        return self.prefetching and self._conn is not None and self._alive()

    def _frame_message(self, frame: Frame, conn: Connection) -> FrameMessage | tuple[str, int, FrameMessage]:
        """What to send for a frame to run: (PREFETCHED, n, message of prefetch n) if it went to this worker as
        prefetch n (the worker uses its copy, or reads the slot again), else the frame."""
        assert self._frames is not None
        p = self._prefetched
        if p is not None and p[0] is frame and p[1] is conn:
            self.frames_prefetched += 1
            return (PREFETCHED, p[2], p[3])
        return self._frames.write(frame)

    def _send_frame(self, conn: Connection, sent: Any, jobs: list[tuple[str, EOIQuery]], ahead: bool) -> None:
        """Send a frame's jobs; its answer will show that the worker read every prefetch sent before it."""
        self._covers = self._prefetch_seq
        conn.send(("frame", sent, jobs, ahead))

    def run_ahead(self, frame: Frame, jobs: Sequence[tuple[str, EOIQuery]]) -> bool:
        """Send a frame's jobs now, while the caller works on; `run_frame` with the same frame and jobs reads
        their results, `discard` undoes them (the worker saves its tools' state first). False, and nothing
        sent, where the tools' state cannot be saved or the worker cannot be reached."""
        self.discard()
        try:
            conn = self._ensure()
        except SandboxError:
            return False  # run_frame starts one and says why
        if not self.rewindable:
            return False
        assert self._frames is not None
        self._busy = True
        try:
            self._send_frame(conn, self._frame_message(frame, conn), list(jobs), True)
        except OSError:
            self._lost()
            return False
        self._holds_frame = True
        self._ahead = _SentAhead(frame, tuple(jobs), conn)
        self.frames_ahead += 1
        return True

    def discard(self) -> None:
        """Undo the frame sent ahead, if any: read its results and drop them, then the worker puts back its
        tools' state from before it. A worker that has to be killed meanwhile is restarted as in `run_frame`."""
        ahead, self._ahead = self._ahead, None
        if ahead is None:
            return
        self.frames_discarded += 1
        if ahead.conn is not self._conn:
            return  # that worker is gone, and its state with it
        limit = self._run_limit_s
        while True:
            kind, info, _ = self._answer(ahead.conn, limit)
            if kind == "gone":
                self._lost(f"died during a frame run ahead: {self._exit_reason()}")
                return
            if kind is None:
                self._lost(f"a program run ahead did not return within {limit:g} s")
                return
            if kind == "done":
                if not self._frame_done(info):
                    return
                break
        self._holds_frame = False  # the worker's copy of its last frame may share the buffer the next one overwrote
        try:
            self._request(("rewind",), RESET_TIMEOUT_S)
        except (TimeoutError, SandboxError):
            pass  # counted in restarts by _request; the new worker starts from a reset state

    def run_frame(self, frame: Frame, jobs: Sequence[tuple[str, EOIQuery]], same_frame: bool) -> list[ExecResult]:
        """Stream the jobs' results back; a job whose worker had to be killed gets an error and the rest go on
        in a new worker. The results of a frame sent ahead (`run_ahead`) with these jobs are read, not run again."""
        ahead = self._ahead
        if ahead is not None and (same_frame or ahead.frame is not frame or ahead.jobs != tuple(jobs)):
            self.discard()
            ahead = None
        self._ahead = None
        results: list[ExecResult | None] = [None] * len(jobs)
        start = 0
        restarts_before = self.restarts
        while start < len(jobs):
            conn = self._ensure()
            todo = list(jobs[start:])
            fresh = not same_frame or not self._holds_frame or self.restarts != restarts_before
            assert self._frames is not None
            self._busy = True
            if ahead is not None and ahead.conn is conn:
                pass  # sent already: read its answers
            else:
                try:
                    self._send_frame(conn, self._frame_message(frame, conn) if fresh else None, todo, False)
                except OSError:
                    self._lost()
                    continue  # a new worker gets the frame
            ahead = None
            self._holds_frame = True
            limit = self._run_limit_s
            done = False
            while not done:
                kind, i, rest = self._answer(conn, limit)
                if kind == "result":
                    results[start + i] = rest[0]
                elif kind == "done":
                    done = True
                    start = len(jobs)
                    self._frame_done(i)
                else:
                    k = next(j for j in range(start, len(jobs)) if results[j] is None)  # results come in order
                    if kind == "gone":
                        reason = self._exit_reason()
                        self._lost(f"died during a program: {reason}")
                        error = ProgramError("crash", "WorkerDied", f"the sandbox worker died during the program "
                                             f"({reason}); it was restarted, and tool state such as tracks was lost")
                    else:
                        self._lost(f"a program did not return within {limit:g} s")
                        error = ProgramError("timeout", "WorkerKilled", f"the program did not return within "
                                             f"{limit:g} s (stuck in a long operation); the worker was killed and "
                                             "restarted, and tool state such as tracks was lost")
                    results[k] = ExecResult(error=error)
                    start = k + 1
                    done = True
        return [r if r is not None else ExecResult(error=ProgramError("crash", "Lost", "no result")) for r in results]
