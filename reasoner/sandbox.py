"""Running programs: validated code, restricted globals, a time budget per run, a memory budget, a worker process.

With `isolation="process"` (the default) the tools and the programs live in a worker process:
the worker caps its own address space (`RLIMIT_AS`: its size after start-up plus the memory
budget), a SIGALRM timer stops a program that overruns its time budget between two bytecodes, and
the parent kills and restarts the worker when a run overruns by `hard_timeout_s` (a program stuck in
one long C call) or the worker dies. `isolation="none"` runs in this process with the same
validation and time budget (main thread only) but no memory cap: for notebooks and trusted code.
README, "The sandbox", says what this guarantees and what not.
"""

from __future__ import annotations

import __future__
import dataclasses
import gc
import os
import pickle
import resource
import secrets
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, Listener
from types import FunctionType
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from mission.frame import Frame
from tools.registry import Registry
from tools.toolkit import ToolConfig, Toolkit, ToolResources
from tools.types import Detection, Mask, Point3D, ScoredLabels, Track

from .doubles import contract_doubles, trial_frame
from .framebuffer import FrameReader, FrameWriter, readonly
from .program import Candidate, EOIQuery, Program, ProgramError
from .validate import SAFE_BUILTINS, SAFE_EXCEPTIONS, validate_program


class SandboxConfig(BaseModel):
    """Budgets and isolation of program runs."""

    model_config = ConfigDict(extra="forbid")

    isolation: Literal["process", "none"] = Field("process", description="worker process, or this process (no memory cap)")
    time_budget_ms: float = Field(1000.0, gt=0, description="per program and frame, tool time included")
    memory_budget_mb: float = Field(1024.0, gt=0, description="growth of the worker's address space allowed")
    hard_timeout_s: float = Field(5.0, gt=0, description="grace after the budgets before the worker is killed")
    max_print_lines: int = Field(50, ge=0)
    max_candidates: int = Field(500, ge=1, description="a program returning more is an error")
    trace: bool = Field(False, description="record every tool call and its result in ExecResult.calls (debugging)")


class ToolError(Exception):
    """A tool rejected its arguments or failed; programs may catch it (`except ToolError:`)."""


class SandboxTimeout(BaseException):
    """Raised inside a program that overran its time budget (not catchable by `except Exception`)."""


class SandboxError(RuntimeError):
    """The sandbox itself failed (the worker could not start)."""


@dataclass(frozen=True)
class ToolCall:
    """One tool call of a traced run: the tool, its arguments, its result, and whether it came from the frame's memo."""

    tool: str
    args: tuple[Any, ...]
    result: Any
    seconds: float
    shared: bool
    kwargs: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ExecResult:
    """One program run: its candidates, or a structured error; wall time and captured prints."""

    candidates: tuple[Candidate, ...] = ()
    error: ProgramError | None = None
    seconds: float = 0.0
    prints: tuple[str, ...] = ()
    calls: tuple[ToolCall, ...] = ()

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass
class _State:
    in_tool: int = 0
    expired: bool = False
    memo: dict[Any, Any] = field(default_factory=dict)
    tracked: dict[str, Any] = field(default_factory=dict)
    prints: list[str] = field(default_factory=list)
    calls: list[ToolCall] | None = None
    full_frame: Any = None
    program_frame: Any = None


def _key(value: Any) -> Any:
    if isinstance(value, (str, int, float, bool, type(None), Detection)):
        return value
    if isinstance(value, (list, tuple)):
        return tuple(_key(v) for v in value)
    return ("id", id(value))


#: Tools that keep state across frames: each program gets its own instance (its own tracker).
STATEFUL_TOOLS = ("track",)


def _fresh_container(value: Any) -> Any:
    """A tool result as a program receives it: lists are copied, so one program cannot change another's."""
    return list(value) if isinstance(value, list) else value


def _message(exc: BaseException) -> str:
    """A bounded description of an exception (its str could be huge or slow)."""
    import reprlib

    r = reprlib.Repr()
    r.maxstring, r.maxother, r.maxlist, r.maxtuple, r.maxdict, r.maxlevel = 300, 200, 6, 6, 6, 3
    args = exc.args
    if len(args) == 1 and isinstance(args[0], str):
        return args[0][:500]
    return ", ".join(r.repr(a) for a in args[:3])[:500]


def _safe_builtins(state: _State, max_lines: int) -> dict[str, Any]:
    import builtins as b

    out: dict[str, Any] = {n: getattr(b, n) for n in SAFE_BUILTINS if n not in ("True", "False", "None", "print")}
    out.update({n: getattr(b, n) for n in SAFE_EXCEPTIONS if n != "ToolError"})

    def print_(*args: Any, sep: str = " ", end: str = "") -> None:
        """Captured print."""
        if len(state.prints) < max_lines:
            state.prints.append(sep.join(str(a) for a in args)[:500])

    out["print"] = print_
    return out


class Executor:
    """Compiles programs into restricted globals and runs them on frames (the part a worker holds)."""

    def __init__(self, tools: dict[str, Callable[..., Any]], config: SandboxConfig, reset: Callable[[], None] | None = None,
                 fresh: Callable[[str], Callable[..., Any]] | None = None) -> None:
        self.config = config
        self.state = _State()
        self._reset = reset
        self._fresh = fresh
        self._tools = {name: self._wrap(name, impl) for name, impl in tools.items()}
        self._doubles = {name: self._wrap(name, impl, "trial") for name, impl in {**tools, **contract_doubles()}.items()}
        self._own: dict[str, dict[str, Callable[..., Any]]] = {}  # program key -> its own stateful tools
        self.programs: dict[str, FunctionType] = {}
        self._timer_ok = threading.current_thread() is threading.main_thread()
        if self._timer_ok:
            signal.signal(signal.SIGALRM, self._on_alarm)

    # ----------------------------------------------------------------------------------- tools
    def _wrap(self, name: str, impl: Callable[..., Any], scope: str = "") -> Callable[..., Any]:
        state = self.state
        stateful = name in STATEFUL_TOOLS

        def call(*args: Any, **kwargs: Any) -> Any:
            if args and args[0] is state.program_frame and state.full_frame is not None:
                args = (state.full_frame, *args[1:])  # tools see the whole frame, programs not its ground truth
            key = (name, scope, _key(args), _key(tuple(sorted(kwargs.items()))))
            hit = state.memo.get(key)
            if hit is not None:
                if state.calls is not None:
                    state.calls.append(ToolCall(name, args, hit[0], 0.0, True, dict(kwargs)))
                return _fresh_container(hit[0])
            if stateful and scope in state.tracked:
                raise ToolError(f"{name} was already called in this frame with other detections; call it once per frame")
            state.in_tool += 1
            t0 = time.perf_counter()
            try:
                out = impl(*args, **kwargs)
            except (ValueError, TypeError, KeyError, IndexError) as exc:
                raise ToolError(f"{name}: {exc}") from None
            finally:
                state.in_tool -= 1
            if state.expired:
                raise SandboxTimeout()
            state.memo[key] = (out, args, kwargs)  # the arguments stay alive: their ids stay unique
            if state.calls is not None:
                state.calls.append(ToolCall(name, args, out, time.perf_counter() - t0, False, dict(kwargs)))
            if stateful:
                state.tracked[scope] = key
            return _fresh_container(out)

        call.__name__ = name
        call.__qualname__ = name
        call.__doc__ = getattr(impl, "__doc__", None)
        return call

    def _on_alarm(self, signum: int, frame: Any) -> None:
        if self.state.in_tool:
            self.state.expired = True
            return
        raise SandboxTimeout()

    # -------------------------------------------------------------------------------- programs
    def _globals(self, tools: dict[str, Callable[..., Any]]) -> dict[str, Any]:
        g: dict[str, Any] = {"__builtins__": _safe_builtins(self.state, self.config.max_print_lines),
                             "__name__": "program"}
        g.update(tools)
        g.update({"Candidate": Candidate, "Detection": Detection, "Mask": Mask, "Point3D": Point3D,
                  "ScoredLabels": ScoredLabels, "Track": Track, "ToolError": ToolError})
        return g

    def _tools_for(self, key: str) -> dict[str, Callable[..., Any]]:
        """The tools a program sees: the shared ones, with its own instance of each stateful tool."""
        tools = dict(self._tools)
        if self._fresh is not None:
            own = self._own.setdefault(key, {})
            for name in STATEFUL_TOOLS:
                if name in tools:
                    own.setdefault(name, self._fresh(name))
                    tools[name] = self._wrap(name, own[name], key)
        return tools

    def compile(self, key: str, program: Program, doubles: bool = False) -> FunctionType | ProgramError:
        """Validate and define a program; its entry function, or the error."""
        tools = self._doubles if doubles else self._tools_for(key)
        checked = validate_program(program.code, tools, program.entry)
        if isinstance(checked, ProgramError):
            return checked
        g = self._globals(tools)
        try:
            # annotations stay strings (never evaluated); nothing is inherited from this module
            code = compile(checked.tree, f"<program {key}>", "exec", flags=__future__.annotations.compiler_flag,
                           dont_inherit=True)
            result = self._timed(lambda: exec(code, g), key)  # the top level only defines functions and constants
        except SyntaxError as exc:
            return ProgramError("syntax", "SyntaxError", exc.msg or "invalid syntax", exc.lineno)
        except (RecursionError, MemoryError, ValueError) as exc:
            return ProgramError("syntax", type(exc).__name__, "the program cannot be compiled (too deeply nested?)")
        if isinstance(result, ProgramError):
            return result
        func = g.get(program.entry)
        if not isinstance(func, FunctionType):
            return ProgramError("validation", "ValidationError", f"'{program.entry}' is not a function")
        return func

    def load(self, key: str, program: Program) -> ProgramError | None:
        """Compile a program for later runs under `key`."""
        func = self.compile(key, program)
        if isinstance(func, ProgramError):
            return func
        self.programs[key] = func
        return None

    def _timed(self, body: Callable[[], Any], key: str) -> Any:
        """Run `body` under the time budget; its value, or a ProgramError."""
        state = self.state
        state.expired = False
        budget = self.config.time_budget_ms / 1000.0
        try:
            if self._timer_ok:
                signal.setitimer(signal.ITIMER_REAL, budget, 0.05)  # repeats until disarmed
            try:
                return body()
            finally:
                if self._timer_ok:
                    signal.setitimer(signal.ITIMER_REAL, 0)
        except SandboxTimeout:
            return ProgramError("timeout", "Timeout", f"the program ran longer than its budget of "
                                f"{self.config.time_budget_ms:g} ms", _line(key))
        except MemoryError:
            gc.collect()
            return ProgramError("memory", "MemoryError", f"the program exceeded the memory budget of "
                                f"{self.config.memory_budget_mb:g} MB", _line(key))
        except RecursionError:
            return ProgramError("runtime", "RecursionError", "maximum recursion depth exceeded", _line(key))
        except ToolError as exc:
            return ProgramError("tool", "ToolError", _message(exc), _line(key))
        except Exception as exc:  # noqa: BLE001 - every program failure becomes a structured error
            return ProgramError("runtime", type(exc).__name__, _message(exc), _line(key))
        finally:
            state.in_tool = 0

    def _run(self, func: FunctionType, key: str, frame: Frame, query: EOIQuery) -> ExecResult:
        self.state.prints = []
        self.state.calls = [] if self.config.trace else None
        t0 = time.perf_counter()
        value = self._timed(lambda: func(frame, query), key)
        seconds = time.perf_counter() - t0
        prints = tuple(self.state.prints)
        calls = tuple(self.state.calls or ())
        self.state.calls = None
        if isinstance(value, ProgramError):
            return ExecResult(error=value, seconds=seconds, prints=prints, calls=calls)
        if not isinstance(value, list) or not all(isinstance(c, Candidate) for c in value):
            what = type(value).__name__ if not isinstance(value, list) else "a list holding " + ", ".join(
                sorted({type(c).__name__ for c in value if not isinstance(c, Candidate)}))
            return ExecResult(error=ProgramError("return_type", "TypeError",
                                                 f"the program must return a list of Candidate, got {what}"),
                              seconds=seconds, prints=prints, calls=calls)
        if len(value) > self.config.max_candidates:
            return ExecResult(error=ProgramError("return_type", "ValueError", f"the program returned {len(value)} "
                                                 f"candidates (at most {self.config.max_candidates})"),
                              seconds=seconds, prints=prints, calls=calls)
        return ExecResult(tuple(value), None, seconds, prints, calls)

    def begin_frame(self, frame: Frame | None = None) -> None:
        """Forget the previous frame's tool results; programs get `frame` without its ground truth (seg)."""
        self.state.memo = {}
        self.state.tracked = {}
        self.state.full_frame = frame
        self.state.program_frame = dataclasses.replace(frame, seg=None) if frame is not None else None

    def run(self, key: str, frame: Frame, query: EOIQuery) -> ExecResult:
        """Run a loaded program on a frame (tool results shared with the frame's other runs)."""
        func = self.programs.get(key)
        if func is None:
            raise KeyError(f"no program loaded under {key!r}")
        if frame is not self.state.full_frame:
            self.begin_frame(frame)
        return self._run(func, key, self.state.program_frame, query)

    def trial(self, program: Program, query: EOIQuery) -> ExecResult:
        """Compile and run a program once against the contract doubles on a synthetic frame."""
        func = self.compile("trial", program, doubles=True)
        if isinstance(func, ProgramError):
            return ExecResult(error=func)
        st = self.state
        saved = (st.memo, st.tracked, st.full_frame, st.program_frame)
        self.begin_frame()
        try:
            return self._run(func, "trial", trial_frame(), query)
        finally:
            st.memo, st.tracked, st.full_frame, st.program_frame = saved

    def reset(self) -> None:
        """Forget per-mission tool state: the shared tools' and every program's own (trackers)."""
        self.begin_frame()
        if self._reset is not None:
            self._reset()
        for own in self._own.values():
            for impl in own.values():
                r = getattr(impl, "reset", None)
                if callable(r):
                    r()


def _line(key: str) -> int | None:
    """The innermost line of the running program in the current exception's traceback."""
    import sys

    tb = sys.exc_info()[2]
    line = None
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == f"<program {key}>":
            line = tb.tb_lineno
        tb = tb.tb_next
    return line


# ---------------------------------------------------------------------------------------- worker

def _vm_size_bytes() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def _make_executor(tools: ToolConfig, resources: ToolResources, config: SandboxConfig) -> Executor:
    kit = Toolkit(tools, resources, Registry.discover(extra=tools.modules))
    return Executor(kit.namespace(), config, kit.reset, kit.fresh)


def _send_result(conn: Connection, head: tuple[Any, ...], res: ExecResult) -> None:
    """Send a result; one that cannot be pickled (a program put odd objects in it) becomes an error."""
    try:
        conn.send((*head, res))
    except (TypeError, AttributeError, ValueError, RecursionError, pickle.PicklingError) as exc:
        conn.send((*head, ExecResult(error=ProgramError("return_type", type(exc).__name__,
                                                        f"the program's result cannot be sent back: {_message(exc)}"),
                                     seconds=res.seconds, prints=res.prints)))


def worker_main(conn: Connection) -> None:
    """The worker process: receive the tool configuration, build and warm up the toolkit, cap memory, serve."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business
    reader: FrameReader | None = None
    try:
        tools, resources, config, frames_path = conn.recv()
        ex = _make_executor(tools, resources, config)
        warm = trial_frame(320, 240)
        try:
            ex._tools["find"](warm, "car")  # start the tools' threads and pools before the cap
        except Exception:  # noqa: BLE001 - a backend may need more than a synthetic frame
            pass
        ex.begin_frame()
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
                    loaded[k] = ProgramError("crash", type(exc).__name__, _message(exc))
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
                    res = ExecResult(error=ProgramError("crash", type(exc).__name__, _message(exc)))
                _send_result(conn, ("result", i), res)
            conn.send(("done", None))
        elif op == "trial":
            try:
                res = ex.trial(msg[1], msg[2])
            except Exception as exc:  # noqa: BLE001
                res = ExecResult(error=ProgramError("crash", type(exc).__name__, _message(exc)))
            _send_result(conn, ("trial",), res)
        elif op == "reset":
            ex.reset()
            conn.send(("reset", None))


class Sandbox:
    """Programs and tools behind one interface, isolated in a worker process (or not: see SandboxConfig)."""

    def __init__(self, tools: ToolConfig | None = None, resources: ToolResources | None = None,
                 config: SandboxConfig | None = None) -> None:
        self.tools = tools or ToolConfig()
        self.resources = dataclasses.replace(resources or ToolResources(), shared={})
        self.config = config or SandboxConfig()
        self._programs: dict[str, Program] = {}
        self._local: Executor | None = None
        self._local_frame: Frame | None = None
        self._proc: subprocess.Popen[bytes] | None = None
        self._conn: Connection | None = None
        self._frames: FrameWriter | None = None
        self._worker_frame = False  # the worker holds the last frame sent (for same_frame runs)
        self.restarts = 0
        if self.config.isolation == "none":
            self._local = _make_executor(self.tools, self.resources, self.config)

    # ------------------------------------------------------------------------------ lifecycle
    def _start(self) -> None:
        key = secrets.token_bytes(16)
        with tempfile.TemporaryDirectory(prefix="neusis-sandbox-") as tmp:
            address = os.path.join(tmp, "socket")
            with Listener(address, family="AF_UNIX", authkey=key) as listener:
                # the worker imports what this process can (plugin tool modules included)
                path = os.pathsep.join(p for p in sys.path if p)
                env = {"OMP_WAIT_POLICY": "PASSIVE",  # idle OpenMP threads must not spin on cores the parent needs
                       **os.environ, "NEUSIS_SANDBOX_KEY": key.hex(), "PYTHONPATH": path}
                self._proc = subprocess.Popen([sys.executable, "-m", "reasoner.worker", address], env=env,
                                              stdin=subprocess.DEVNULL)
                listener._listener._socket.settimeout(120)  # type: ignore[attr-defined]
                try:
                    parent = listener.accept()
                except OSError:
                    self._kill()
                    raise SandboxError("the sandbox worker did not connect within 120 s") from None
        self._conn = parent
        if self._frames is None:
            self._frames = FrameWriter()
        parent.send((self.tools, self.resources, self.config, str(self._frames.path)))
        if not parent.poll(120):
            self._kill()
            raise SandboxError("the sandbox worker did not start within 120 s")
        try:
            status, info = parent.recv()
        except EOFError:
            self._kill()
            raise SandboxError("the sandbox worker died while starting") from None
        if status != "ready":
            self._kill()
            raise SandboxError(f"the sandbox worker could not build the tools: {info}")
        if self._programs:
            self._request(("load", dict(self._programs)), 60)

    def _alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def _kill(self) -> None:
        self._worker_frame = False
        if self._alive():
            assert self._proc is not None
            self._proc.kill()
            self._proc.wait(5)
        if self._conn is not None:
            self._conn.close()
        self._proc, self._conn = None, None

    def _ensure(self) -> Connection:
        if self._conn is None or not self._alive():
            if self._conn is not None:  # died between calls (OOM killer, an outside kill)
                self._kill()
                self.restarts += 1
            self._start()
        assert self._conn is not None
        return self._conn

    def _request(self, msg: tuple[Any, ...], timeout_s: float) -> Any:
        conn = self._ensure()
        try:
            conn.send(msg)
        except OSError:
            self._kill()
            self.restarts += 1
            raise SandboxError("the sandbox worker died") from None
        if not conn.poll(timeout_s):
            self._kill()
            self.restarts += 1
            raise TimeoutError(f"the sandbox worker did not answer within {timeout_s:g} s")
        try:
            return conn.recv()[1]
        except EOFError:
            self._kill()
            self.restarts += 1
            raise SandboxError("the sandbox worker died") from None

    def close(self) -> None:
        """Stop the worker."""
        if self._conn is not None:
            try:
                self._conn.send(("stop",))
            except (OSError, ValueError):
                pass
            if self._proc is not None:
                try:
                    self._proc.wait(2)
                except subprocess.TimeoutExpired:
                    pass
        self._kill()
        if self._frames is not None:
            self._frames.close()
            self._frames = None

    def __enter__(self) -> "Sandbox":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------------ API
    def load(self, programs: dict[str, Program]) -> dict[str, ProgramError | None]:
        """Validate and compile programs under their keys; the error of each one that failed."""
        if self._local is not None:
            out = {k: self._local.load(k, p) for k, p in programs.items()}
        else:
            out = {}
            limit = self.config.time_budget_ms / 1000 + self.config.hard_timeout_s
            for k, p in programs.items():  # one at a time: a program that hangs at load is the one named
                try:
                    out[k] = self._request(("load", {k: p}), limit)[k]
                except TimeoutError:
                    out[k] = ProgramError("timeout", "WorkerKilled", f"loading the program did not finish within "
                                          f"{limit:g} s; the worker was restarted")
                except SandboxError as exc:
                    out[k] = ProgramError("crash", "WorkerDied", str(exc))
                if out[k] is None:
                    self._programs[k] = p
        self._programs.update({k: p for k, p in programs.items() if out[k] is None})
        return out

    def trial(self, program: Program, query: EOIQuery) -> ExecResult:
        """Run a program once against contract doubles (see `reasoner.doubles`)."""
        if self._local is not None:
            return self._local.trial(program, query)
        limit = 2 * self.config.time_budget_ms / 1000 + self.config.hard_timeout_s
        try:
            return self._request(("trial", program, query), limit)
        except (TimeoutError, SandboxError) as exc:
            return ExecResult(error=ProgramError("timeout" if isinstance(exc, TimeoutError) else "crash",
                                                 type(exc).__name__, f"{exc}; the worker was restarted"))

    def reset(self) -> None:
        """Forget per-mission tool state (tracks)."""
        if self._local is not None:
            self._local.reset()
        elif self._conn is not None:
            self._request(("reset",), 30)

    def run_frame(self, frame: Frame, jobs: Sequence[tuple[str, EOIQuery]], same_frame: bool = False) -> list[ExecResult]:
        """Run each (program key, query) on the frame, tool results shared; one result per job, in order.
        `same_frame`: the frame is the previous call's, whose tool results (and tracker step) are reused.
        A job whose worker had to be killed gets a timeout or crash error; the rest run in a new worker."""
        if self._local is not None:
            if not same_frame or self._local_frame is None:
                self._local_frame = readonly(frame)
                self._local.begin_frame(self._local_frame)
            return [self._local.run(k, self._local_frame, q) for k, q in jobs]
        results: list[ExecResult | None] = [None] * len(jobs)
        start = 0
        restarts_before = self.restarts
        while start < len(jobs):
            conn = self._ensure()
            todo = list(jobs[start:])
            fresh = not same_frame or not self._worker_frame or self.restarts != restarts_before
            assert self._frames is not None
            try:
                conn.send(("frame", self._frames.write(frame) if fresh else None, todo))
            except OSError:
                self._kill()
                self.restarts += 1
                continue  # a new worker gets the frame
            self._worker_frame = True
            limit = self.config.time_budget_ms / 1000 + self.config.hard_timeout_s
            done = False
            while not done:
                alive = conn.poll(limit)
                try:
                    kind, i, *rest = conn.recv() if alive else (None, None)
                except EOFError:
                    alive, kind = False, None
                if kind == "result":
                    results[start + i] = rest[0]
                elif kind == "done":
                    done = True
                    start = len(jobs)
                if not alive:
                    k = next(j for j in range(start, len(jobs)) if results[j] is None)  # results come in order
                    time.sleep(0.05)
                    dead = not self._alive()
                    self._kill()
                    self.restarts += 1
                    results[k] = ExecResult(error=ProgramError(
                        "crash" if dead else "timeout", "WorkerKilled" if not dead else "WorkerDied",
                        "the sandbox worker died during the program" if dead else
                        f"the program did not return within {limit:g} s (stuck in a long operation); the worker "
                        "was killed and restarted, and tool state such as tracks was lost"))
                    start = k + 1
                    done = True
        return [r if r is not None else ExecResult(error=ProgramError("crash", "Lost", "no result")) for r in results]

    @property
    def worker_pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None
