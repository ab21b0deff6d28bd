"""The restricted executor: validated programs compiled into the contract's globals, run on frames under a time budget.

The time budget is a SIGALRM timer that stops a program between two bytecodes: in its own code, in
its own instance of a stateful tool, or in code of its own that a tool runs (a generator it passed);
inside a shared tool it waits for the tool to return or fail (tool inputs are bounded, so that is soon),
and no tool call starts after it. Its
handler is installed only around a timed run and the previous one restored after, and only in the
main thread (elsewhere programs run untimed). Tool results are shared between the programs of a
frame, read-only (containers copied for each program); each program gets its own instance of every
stateful tool. Two programs whose own instances are in the same state (they have had the same calls since
the mission began) and that call it with the same argument objects in a frame (the detections `find` shared)
get the same result: the second takes a copy of the first's new state instead of computing it again
(`Executor._adopt`; bit for bit what it would have computed, since a stateful backend is deterministic).
Every run executes the program's top level afresh, so nothing a program builds survives to its next run,
and an `except` clause cannot catch a resource error (`RESOURCE_ERRORS`).
"""

from __future__ import annotations

import __future__
import ast
import dataclasses
import gc
import itertools
import math
import reprlib
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import CodeType, FunctionType
from typing import Any, Protocol

import numpy as np

from mission.frame import Frame
from tools.toolkit import keeps_state, stateful_backends_rewind
from tools.types import Detection

from .contract import ProgramContract, ToolError
from .doubles import contract_doubles, trial_frame
from .program import Candidate, EOIQuery, Program, ProgramError
from .sandbox_config import (ALARM_REPEAT_S, MAX_MESSAGE_CHARS, MAX_POINT_SAMPLES, MAX_PRINT_CHARS, MAX_TOOL_ITEMS,
                             MESSAGE_REPR_LIMITS, WARM_UP_FRAME, SandboxConfig)
from .validate import validate_program

#: Tools that keep state across frames: each program gets its own instance (its own tracker).
STATEFUL_TOOLS = ("track",)
#: Errors a program's `except` clause never keeps: the run ends with them (memory, runtime).
RESOURCE_ERRORS = (MemoryError, RecursionError)
#: The global name of `_resource_guard` in a program's globals (a name programs cannot write).
GUARD_NAME = "_resource_guard"
#: The filename prefix of a program's code objects (tracebacks, and telling program code from tool code).
PROGRAM_FILE = "<program "


class SandboxTimeout(BaseException):
    """Raised inside a program that overran its time budget (not catchable by `except Exception`)."""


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
    tool_seconds: Mapping[str, float] = field(default_factory=dict)
    """Seconds spent in each tool during the run; a result another run of the frame computed first costs nothing,
    a tracker's state copied from another program's (`Executor._adopt`) the copy."""

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class CompiledProgram:
    """A validated program's code (except clauses guarded), its entry function's name and the tools it sees."""

    code: CodeType
    entry: str
    tools: dict[str, Callable[..., Any]]


@dataclass
class _State:
    in_tool: int = 0  # shared tools running (the timer waits for them)
    armed: bool = False
    expired: bool = False
    memo: dict[Any, Any] = field(default_factory=dict)
    tracked: dict[str, Any] = field(default_factory=dict)
    # (tool, state token before, argument key) -> (state token after, result, the instance that computed it):
    # this frame's calls of programs' own stateful tools, for another program in the same state (`_adopt`)
    advanced: dict[Any, Any] = field(default_factory=dict)
    prints: list[str] = field(default_factory=list)
    calls: list[ToolCall] | None = None
    tool_seconds: dict[str, float] = field(default_factory=dict)
    full_frame: Any = None
    program_frame: Any = None


def _key(value: Any) -> Any:
    if isinstance(value, (str, int, float, bool, type(None), Detection)):
        return value
    if isinstance(value, (list, tuple)):
        return tuple(_key(v) for v in value)
    return ("id", id(value))


def _identity(value: Any) -> Any:
    """A key equal only for the same objects: str, int, float, bool and None by type and value (1, 1.0 and True
    differ), tuples and lists item by item, anything else (a Detection, a frame) by identity."""
    if isinstance(value, (str, int, float, bool, type(None))):
        return (type(value), value, math.copysign(1.0, value) if isinstance(value, float) else None)
    if isinstance(value, (list, tuple)):
        return (type(value), tuple(_identity(v) for v in value))
    return ("id", id(value))


def _shares_state(impl: object) -> bool:
    """A stateful backend instance whose state can be copied into another (`snapshot()` / `restore(state)`)."""
    return keeps_state(impl) and stateful_backends_rewind(impl)


def _frozen(value: Any) -> Any:
    """A tool result as the frame's memo keeps it: arrays become read-only views (shared, never written)."""
    if isinstance(value, np.ndarray):
        view = value.view()
        view.flags.writeable = False
        return view
    if isinstance(value, list):
        return [_frozen(v) for v in value]
    if isinstance(value, tuple):
        return tuple(_frozen(v) for v in value)
    if isinstance(value, dict):
        return {k: _frozen(v) for k, v in value.items()}
    return value


def _handout(value: Any) -> Any:
    """A memoised result as a program receives it: containers are copied, so one program cannot change another's."""
    if isinstance(value, list):
        return [_handout(v) for v in value]
    if isinstance(value, dict):
        return {k: _handout(v) for k, v in value.items()}
    return value


def _check_tool_inputs(name: str, args: tuple[Any, ...], kwargs: dict[str, Any]) -> None:
    """Refuse a tool call whose list arguments are longer than MAX_TOOL_ITEMS (a shared tool's time is bounded by its inputs)."""
    for value in (*args, *kwargs.values()):
        if isinstance(value, (list, tuple, set, frozenset, dict)) and len(value) > MAX_TOOL_ITEMS:
            raise ToolError(f"{name}: at most {MAX_TOOL_ITEMS} items per argument, got {len(value)}")


def _resource_guard() -> None:
    """Injected first into every `except` clause of a program: re-raise a resource error it would have caught."""
    exc = sys.exc_info()[1]
    if isinstance(exc, RESOURCE_ERRORS):
        raise exc


class _GuardHandlers(ast.NodeTransformer):
    """Prepend `_resource_guard()` to every except clause (after validation: programs cannot name it)."""

    def visit_ExceptHandler(self, node: ast.ExceptHandler) -> ast.ExceptHandler:
        self.generic_visit(node)
        call = ast.Expr(ast.Call(ast.Name(GUARD_NAME, ast.Load()), [], []))
        node.body.insert(0, ast.copy_location(call, node))
        return node


def _result_problem(value: list[Any], max_candidates: int) -> str | None:
    """Why a program's result is over the limits at the boundary (candidates, depth samples), or None."""
    if len(value) > max_candidates:
        return f"the program returned {len(value)} candidates (at most {max_candidates})"
    for c in value:
        samples = c.point.samples
        if samples is not None and len(samples) > MAX_POINT_SAMPLES:
            return f"a candidate's point carries {len(samples)} depth samples (at most {MAX_POINT_SAMPLES})"
    return None


def error_message(exc: BaseException) -> str:
    """A bounded description of an exception (its str could be huge or slow)."""
    r = reprlib.Repr()
    for name, value in MESSAGE_REPR_LIMITS.items():
        setattr(r, name, value)
    args = exc.args
    if len(args) == 1 and isinstance(args[0], str):
        return args[0][:MAX_MESSAGE_CHARS]
    return ", ".join(r.repr(a) for a in args[:3])[:MAX_MESSAGE_CHARS]


def _captured_print(state: _State, max_lines: int) -> Callable[..., None]:
    """The `print` programs get: the first `max_lines` lines go to `state.prints`, nothing to the terminal."""

    def print_(*args: Any, sep: str = " ", end: str = "") -> None:
        """Captured print."""
        if len(state.prints) < max_lines:
            state.prints.append(sep.join(str(a) for a in args)[:MAX_PRINT_CHARS])

    return print_


def _line(key: str) -> int | None:
    """The innermost line of the running program in the current exception's traceback."""
    tb = sys.exc_info()[2]
    line = None
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == f"{PROGRAM_FILE}{key}>":
            line = tb.tb_lineno
        tb = tb.tb_next
    return line


class ToolState(Protocol):
    """What the executor needs of the toolkit beyond its tools (`tools.toolkit.Toolkit` is one): per-mission
    state reset, saved and put back, and a new instance of a stateful tool for each program."""

    rewindable: bool

    def reset(self) -> None: ...

    def fresh(self, name: str) -> Callable[..., Any]: ...

    def snapshot(self) -> Any: ...

    def restore(self, state: Any) -> None: ...

    prefetching: bool

    def prefetch(self, frame: Frame) -> bool: ...


class Executor:
    """Compiles programs into restricted globals and runs them on frames (the part a worker holds)."""

    def __init__(self, tools: dict[str, Callable[..., Any]], config: SandboxConfig, contract: ProgramContract,
                 kit: ToolState | None = None) -> None:
        self.config = config
        self.contract = contract
        self.state = _State()
        self._kit = kit
        self._tools = {name: self._wrap(name, impl) for name, impl in tools.items()}
        doubles = {**tools, **contract_doubles(contract.tools)}
        self._doubles = {name: self._wrap(name, impl, "trial") for name, impl in doubles.items()}
        self._own: dict[str, dict[str, Callable[..., Any]]] = {}  # program key -> its own stateful tools
        # (program key, tool) -> token of its own instance's state: equal tokens, equal states (0: as made or
        # reset; a new token for every call computed, the donor's after a copy of its state; `_adopt`)
        self._tokens: dict[tuple[str, str], int] = {}
        self._new_token = itertools.count(1).__next__
        self.programs: dict[str, CompiledProgram] = {}
        self.between_tools: Callable[[], None] | None = None
        """Called after each tool call that ran (not one the memo answered), where the timer cannot stop it:
        the worker looks there for a frame to prefetch (`prefetch`) while a program works on this one."""

    # ----------------------------------------------------------------------------------- tools
    def _wrap(self, name: str, impl: Callable[..., Any], scope: str = "") -> Callable[..., Any]:
        state = self.state
        stateful = name in STATEFUL_TOOLS
        own = stateful and bool(scope) and _shares_state(impl)  # a program's own instance that another may copy
        token = (scope, name)  # its state token's key in `_tokens`

        def call(*args: Any, **kwargs: Any) -> Any:
            if args and args[0] is state.program_frame and state.full_frame is not None:
                args = (state.full_frame, *args[1:])  # tools see the whole frame, programs not its ground truth
            key = (name, scope, _key(args), _key(tuple(sorted(kwargs.items()))))
            hit = state.memo.get(key)
            if hit is not None:
                if state.calls is not None:
                    state.calls.append(ToolCall(name, args, hit[0], 0.0, True, dict(kwargs)))
                return _handout(hit[0])
            if state.expired:
                raise SandboxTimeout()  # out of time already (the alarm landed in an earlier tool): no new call
            if stateful and scope in state.tracked:
                raise ToolError(f"{name} was already called in this frame with other detections; call it once per frame")
            _check_tool_inputs(name, args, kwargs)
            if own:
                before = (name, self._tokens.get(token, 0), _identity(args), _identity(tuple(sorted(kwargs.items()))))
                adopted = self._adopt(token, impl, state.advanced.get(before))
                if adopted is not None:
                    out, seconds = adopted
                    state.memo[key] = (out, args, kwargs)  # a second call with these arguments: as if computed
                    state.tracked[scope] = key
                    if state.calls is not None:
                        state.calls.append(ToolCall(name, args, out, seconds, True, dict(kwargs)))
                    return _handout(out)
                self._tokens[token] = self._new_token()  # changing: until it returns, equal to no other state
            shared = not (stateful and scope)  # a program's own tool may be stopped inside: only its state suffers
            state.in_tool += shared
            t0 = time.perf_counter()
            try:
                out = _frozen(impl(*args, **kwargs))
            except (ValueError, TypeError, KeyError, IndexError) as exc:
                if state.expired:  # the alarm landed inside this tool: a ToolError the program catches would hide it
                    raise SandboxTimeout() from None
                raise ToolError(f"{name}: {exc}") from None
            finally:
                state.in_tool -= shared
                state.tool_seconds[name] = state.tool_seconds.get(name, 0.0) + time.perf_counter() - t0
            if self.between_tools is not None:
                state.in_tool += 1  # the timer waits for it as for a shared tool
                try:
                    self.between_tools()
                finally:
                    state.in_tool -= 1
            if state.expired:
                raise SandboxTimeout()
            state.memo[key] = (out, args, kwargs)  # the arguments stay alive: their ids stay unique
            if own:
                state.advanced[before] = (self._tokens[token], out, impl)
            if state.calls is not None:
                state.calls.append(ToolCall(name, args, out, time.perf_counter() - t0, False, dict(kwargs)))
            if stateful:
                state.tracked[scope] = key
            return _handout(out)

        call.__name__ = name
        call.__qualname__ = name
        call.__doc__ = getattr(impl, "__doc__", None)
        return call

    def _adopt(self, token: tuple[str, str], impl: Any,
               advanced: tuple[int, Any, Any] | None) -> tuple[Any, float] | None:
        """When another program's own instance, from the state this one is in, already made this call in this
        frame (`advanced`): copy its new state into `impl`; its result and the copy's seconds, else None."""
        if advanced is None:
            return None
        after, out, donor = advanced
        t0 = time.perf_counter()
        self._tokens[token] = self._new_token()  # being copied: a copy cut short equals no other state
        try:
            impl.restore(donor.snapshot())
        finally:
            seconds = time.perf_counter() - t0
            self.state.tool_seconds[token[1]] = self.state.tool_seconds.get(token[1], 0.0) + seconds
        self._tokens[token] = after
        return out, seconds

    def warm_up(self) -> None:
        """Call `find` on a synthetic frame, and on a second one prefetched (`prefetching`), so that the tools'
        threads and pools start now, the prefetching ones' too (before the worker caps its memory); then forget
        them."""
        for ahead in (False, True):
            if ahead and not self.prefetching:
                break
            try:
                frame = trial_frame(*WARM_UP_FRAME)
                if ahead:
                    self.prefetch(frame)
                self._tools["find"](frame, "car")  # with a prefetch, it waits for the prefetch's own thread
            except Exception:  # noqa: BLE001 - a backend may need more than a synthetic frame
                pass
        self.begin_frame()

    @property
    def prefetching(self) -> bool:
        """Whether frames are prefetched: `SandboxConfig.prefetch` is on and a tool can start its work on a frame
        before programs get it (`prefetch`)."""
        return self.config.prefetch and self._kit is not None and self._kit.prefetching

    def prefetch(self, frame: Frame) -> bool:
        """Let the tools start their work on a frame that programs get next (`tools.toolkit.prefetches`), on
        their own threads; what the tools return does not change. Whether any tool did (none when not
        `prefetching`)."""
        return self.prefetching and self._kit is not None and self._kit.prefetch(frame)

    def _on_alarm(self, signum: int, frame: Any) -> None:
        if not self.state.armed:
            return  # an alarm still pending after the run was disarmed
        in_program = frame is not None and frame.f_code.co_filename.startswith(PROGRAM_FILE)
        if self.state.in_tool and not in_program:
            self.state.expired = True  # a shared tool is running: stop the program when it returns
            return
        raise SandboxTimeout()

    # -------------------------------------------------------------------------------- programs

    def _tools_for(self, key: str) -> dict[str, Callable[..., Any]]:
        """The tools a program sees: the shared ones, with its own instance of each stateful tool."""
        tools = dict(self._tools)
        if self._kit is not None:
            own = self._own.setdefault(key, {})
            for name in STATEFUL_TOOLS:
                if name in tools:
                    own.setdefault(name, self._kit.fresh(name))
                    tools[name] = self._wrap(name, own[name], key)
        return tools

    def compile(self, key: str, program: Program, doubles: bool = False) -> CompiledProgram | ProgramError:
        """Validate and compile a program, and define it once to check its entry function; the compiled
        program, or the error."""
        tools = self._doubles if doubles else self._tools_for(key)
        checked = validate_program(program.code, tools, program.entry, self.contract)
        if isinstance(checked, ProgramError):
            return checked
        tree = ast.fix_missing_locations(_GuardHandlers().visit(checked.tree))
        try:
            # annotations stay strings (never evaluated); nothing is inherited from this module
            code = compile(tree, f"{PROGRAM_FILE}{key}>", "exec", flags=__future__.annotations.compiler_flag,
                           dont_inherit=True)
        except SyntaxError as exc:
            return ProgramError("syntax", "SyntaxError", exc.msg or "invalid syntax", exc.lineno)
        except (RecursionError, MemoryError, ValueError) as exc:
            return ProgramError("syntax", type(exc).__name__, "the program cannot be compiled (too deeply nested?)")
        compiled = CompiledProgram(code, program.entry, tools)
        func = self._timed(lambda: self._define(compiled), key)
        return func if isinstance(func, ProgramError) else compiled

    def _define(self, compiled: CompiledProgram) -> FunctionType | ProgramError:
        """Run the program's top level (functions and constants only) in fresh globals; its entry function."""
        g = self.contract.program_globals(compiled.tools, _captured_print(self.state, self.config.max_print_lines))
        g[GUARD_NAME] = _resource_guard
        exec(compiled.code, g)
        func = g.get(compiled.entry)
        if not isinstance(func, FunctionType):
            return ProgramError("validation", "ValidationError", f"'{compiled.entry}' is not a function")
        return func

    def load(self, key: str, program: Program) -> ProgramError | None:
        """Compile a program for later runs under `key`."""
        compiled = self.compile(key, program)
        if isinstance(compiled, ProgramError):
            return compiled
        self.programs[key] = compiled
        return None

    def _timed(self, body: Callable[[], Any], key: str) -> Any:
        """Run `body` under the time budget (SIGALRM, main thread only); its value, or a ProgramError."""
        state = self.state
        state.expired = False
        budget = self.config.time_budget_ms / 1000.0
        timed = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGALRM, self._on_alarm) if timed else None
        try:
            if timed:
                state.armed = True
                signal.setitimer(signal.ITIMER_REAL, budget, ALARM_REPEAT_S)  # repeats until disarmed
            try:
                return body()
            finally:
                if timed:
                    state.armed = False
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
            return ProgramError("tool", "ToolError", error_message(exc), _line(key))
        except Exception as exc:  # noqa: BLE001 - every program failure becomes a structured error
            return ProgramError("runtime", type(exc).__name__, error_message(exc), _line(key))
        finally:
            state.in_tool = 0
            if timed:
                signal.signal(signal.SIGALRM, previous if previous is not None else signal.SIG_DFL)

    def _run(self, compiled: CompiledProgram, key: str, frame: Frame, query: EOIQuery) -> ExecResult:
        self.state.prints = []
        self.state.calls = [] if self.config.trace else None
        self.state.tool_seconds = {}

        def body() -> Any:
            func = self._define(compiled)  # afresh: no state survives from the program's last run
            return func if isinstance(func, ProgramError) else func(frame, query)

        t0 = time.perf_counter()
        value = self._timed(body, key)
        seconds = time.perf_counter() - t0
        prints = tuple(self.state.prints)
        calls = tuple(self.state.calls or ())
        self.state.calls = None
        tools = dict(self.state.tool_seconds)
        if isinstance(value, ProgramError):
            return ExecResult(error=value, seconds=seconds, prints=prints, calls=calls, tool_seconds=tools)
        result = self.contract.result
        if not isinstance(value, list) or not all(isinstance(c, result) for c in value):
            what = type(value).__name__ if not isinstance(value, list) else "a list holding " + ", ".join(
                sorted({type(c).__name__ for c in value if not isinstance(c, result)}))
            return ExecResult(error=ProgramError("return_type", "TypeError",
                                                 f"the program must return a list of {result.__name__}, got {what}"),
                              seconds=seconds, prints=prints, calls=calls, tool_seconds=tools)
        problem = _result_problem(value, self.config.max_candidates)
        if problem is not None:
            return ExecResult(error=ProgramError("return_type", "ValueError", problem),
                              seconds=seconds, prints=prints, calls=calls, tool_seconds=tools)
        return ExecResult(tuple(value), None, seconds, prints, calls, tools)

    def begin_frame(self, frame: Frame | None = None) -> None:
        """Forget the previous frame's tool results; programs get `frame` without its ground truth (seg)."""
        self.state.memo = {}
        self.state.tracked = {}
        self.state.advanced = {}
        self.state.full_frame = frame
        self.state.program_frame = dataclasses.replace(frame, seg=None) if frame is not None else None

    def run(self, key: str, frame: Frame, query: EOIQuery) -> ExecResult:
        """Run a loaded program on a frame (tool results shared with the frame's other runs)."""
        compiled = self.programs.get(key)
        if compiled is None:
            raise KeyError(f"no program loaded under {key!r}")
        if frame is not self.state.full_frame:
            self.begin_frame(frame)
        return self._run(compiled, key, self.state.program_frame, query)

    def trial(self, program: Program, query: EOIQuery) -> ExecResult:
        """Compile and run a program once against the contract doubles on a synthetic frame."""
        compiled = self.compile("trial", program, doubles=True)
        if isinstance(compiled, ProgramError):
            return ExecResult(error=compiled)
        st = self.state
        saved = (st.memo, st.tracked, st.advanced, st.full_frame, st.program_frame)
        self.begin_frame()
        try:
            return self._run(compiled, "trial", trial_frame(), query)
        finally:
            st.memo, st.tracked, st.advanced, st.full_frame, st.program_frame = saved

    def reset(self) -> None:
        """Forget per-mission tool state: the shared tools' and every program's own (trackers)."""
        self.begin_frame()
        self._tokens.clear()  # every instance back as made
        if self._kit is not None:
            self._kit.reset()
        for own in self._own.values():
            for impl in own.values():
                if keeps_state(impl):
                    impl.reset()  # type: ignore[attr-defined]

    @property
    def rewindable(self) -> bool:
        """Whether `snapshot` and `restore` cover all tool state (every stateful backend can save its own)."""
        return self._kit is not None and self._kit.rewindable

    def snapshot(self) -> object:
        """The tools' per-mission state (the shared backends' and every program's own trackers), for `restore`:
        a frame run ahead of the caller's decision is undone with it. Needs `rewindable`."""
        if not self.rewindable:
            raise RuntimeError("a tool backend keeps state without snapshot()/restore(); frames cannot be undone")
        assert self._kit is not None
        taken: dict[tuple[str, int], object] = {}  # (tool, token) -> one snapshot for the instances in that state
        own: dict[str, dict[str, object]] = {}
        for key, tools in self._own.items():
            own[key] = {}
            for name, impl in tools.items():
                if keeps_state(impl):
                    state = (name, self._tokens.get((key, name), 0))
                    if state not in taken:  # `restore` copies what it is given, so equal states share one
                        taken[state] = impl.snapshot()
                    own[key][name] = taken[state]
        return self._kit.snapshot(), own, dict(self._tokens)

    def restore(self, saved: object) -> None:
        """Put back the tool state `snapshot` took; the next frame starts afresh (no memoised results)."""
        assert self._kit is not None
        shared, own, tokens = saved  # type: ignore[misc]
        self._kit.restore(shared)
        self._tokens = dict(tokens)  # an instance made after the snapshot is reset below: token 0, as made
        for key, tools in self._own.items():
            for name, impl in tools.items():
                if name in own.get(key, {}):
                    impl.restore(own[key][name])
                elif keeps_state(impl):  # made after the snapshot: it had no state then
                    impl.reset()
        self.begin_frame()
