"""Running programs: validated code, restricted globals, a time budget per run, a memory budget, a worker process.

With `isolation="process"` (the default) the tools and the programs live in a worker process
(`worker.py`, driven from here by `worker_process.py`): the worker caps its own address space, the
executor's SIGALRM timer stops a program that overruns its time budget between two bytecodes, and
the parent kills and restarts the worker when a run overruns by `hard_timeout_s` (a program stuck in
one long C call) or the worker dies. `isolation="none"` runs the executor in this process with the
same validation and time budget (main thread only) but no memory cap: for notebooks and trusted code.
README, "The sandbox", says what this guarantees and what not.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from mission.frame import Frame
from tools.toolkit import ToolConfig, ToolResources

from .confine import Confinement
from .contract import ToolError
from .executor import ExecResult, Executor
from .framebuffer import readonly
from .program import EOIQuery, Program, ProgramError
from .sandbox_config import SandboxConfig
from .sandbox_tools import build_executor
from .worker_process import SandboxError, WorkerLaunch, WorkerProcess

__all__ = ["ExecResult", "Sandbox", "SandboxConfig", "SandboxError", "ToolError", "WorkerLaunch"]


class Sandbox:
    """Programs and tools behind one interface, isolated in a worker process (or not: see SandboxConfig)."""

    def __init__(self, tools: ToolConfig | None = None, resources: ToolResources | None = None,
                 config: SandboxConfig | None = None, launch: WorkerLaunch | None = None) -> None:
        """`launch`: a worker started ahead (`WorkerLaunch`), adopted at the first request (closed if unused)."""
        self.tools = tools or ToolConfig()
        self.resources = dataclasses.replace(resources or ToolResources(), shared={})
        self.config = config or SandboxConfig()
        self._local: Executor | None = None
        self._local_frame: Frame | None = None
        self._worker: WorkerProcess | None = None
        if self.config.isolation == "none":
            if launch is not None:
                launch.close()
            self._local = build_executor(self.tools, self.resources, self.config)
        else:
            self._worker = WorkerProcess(self.tools, self.resources, self.config, launch)

    def close(self) -> None:
        """Stop the worker."""
        if self._worker is not None:
            self._worker.close()

    def __enter__(self) -> "Sandbox":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def restarts(self) -> int:
        """How many times the worker was killed or found dead and replaced."""
        return self._worker.restarts if self._worker is not None else 0

    @property
    def restart_reasons(self) -> tuple[str, ...]:
        """Why each restart happened, in order."""
        return tuple(self._worker.restart_reasons) if self._worker is not None else ()

    @property
    def confinement(self) -> Confinement | None:
        """What the current worker gave up at start-up (None before it started, or without a worker)."""
        return self._worker.confinement if self._worker is not None else None

    @property
    def worker_pid(self) -> int | None:
        return self._worker.pid if self._worker is not None else None

    # ------------------------------------------------------------------------------------ API
    def load(self, programs: dict[str, Program]) -> dict[str, ProgramError | None]:
        """Validate and compile programs under their keys; the error of each one that failed."""
        if self._local is not None:
            return {k: self._local.load(k, p) for k, p in programs.items()}
        assert self._worker is not None
        return self._worker.load(programs)

    def trial(self, program: Program, query: EOIQuery) -> ExecResult:
        """Run a program once against contract doubles (see `reasoner.doubles`)."""
        if self._local is not None:
            return self._local.trial(program, query)
        assert self._worker is not None
        return self._worker.trial(program, query)

    def reset(self) -> None:
        """Forget per-mission tool state (tracks)."""
        if self._local is not None:
            self._local.reset()
        elif self._worker is not None:
            self._worker.reset()

    def run_frame(self, frame: Frame, jobs: Sequence[tuple[str, EOIQuery]], same_frame: bool = False) -> list[ExecResult]:
        """Run each (program key, query) on the frame, tool results shared; one result per job, in order.
        `same_frame`: the frame is the previous call's, whose tool results (and tracker step) are reused.
        A job whose worker had to be killed gets a timeout or crash error; the rest run in a new worker."""
        if self._local is not None:
            if not same_frame or self._local_frame is None:
                self._local_frame = readonly(frame)
                self._local.begin_frame(self._local_frame)
            return [self._local.run(k, self._local_frame, q) for k, q in jobs]
        assert self._worker is not None
        return self._worker.run_frame(frame, jobs, same_frame)

    def run_ahead(self, frame: Frame, jobs: Sequence[tuple[str, EOIQuery]]) -> bool:
        """Start the jobs on a frame the caller may still take back, and return at once: `run_frame(frame, jobs)`
        then reads their results, and `discard()` undoes them (tool state included, so the next frame sees
        the tools as if this one never ran). False, and nothing started, without a worker to run them beside
        the caller (`isolation="none"`) or where a tool backend's state cannot be saved. A worker that has
        to be killed while it runs such a frame is restarted and counted as any other (`restarts`)."""
        return self._worker.run_ahead(frame, jobs) if self._worker is not None else False

    @property
    def can_prefetch(self) -> bool:
        """Whether a worker runs whose tools can start on a frame early (`prefetch` on, a backend with
        `prefetch`): what `prefetch` needs."""
        return self._worker is not None and self._worker.can_prefetch

    def prefetch(self, frame: Frame) -> bool:
        """Hand the worker a frame the caller will run next, so that its tools start on it while it runs the
        frame before (`WorkerProcess.prefetch`); results do not change. False, and nothing done, without a
        worker (`isolation="none"`), before a worker has started, or with `prefetch` off."""
        return self._worker.prefetch(frame) if self._worker is not None else False

    def discard(self) -> None:
        """Undo the frame started by `run_ahead`, if its results were not read."""
        if self._worker is not None:
            self._worker.discard()

    @property
    def frames_ahead(self) -> tuple[int, int]:
        """Frames started by `run_ahead`, and how many of them were undone."""
        w = self._worker
        return (w.frames_ahead, w.frames_discarded) if w is not None else (0, 0)

    @property
    def frames_prefetched(self) -> int:
        """Frames run from a prefetch (`prefetch`, then `run_ahead` or `run_frame` of the same frame)."""
        return self._worker.frames_prefetched if self._worker is not None else 0
