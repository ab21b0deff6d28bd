"""The sandbox's budgets (`SandboxConfig`) and its fixed limits, every one named here."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class SandboxConfig(BaseModel):
    """Budgets and isolation of program runs."""

    model_config = ConfigDict(extra="forbid")

    isolation: Literal["process", "none"] = Field("process", description="worker process, or this process (no memory cap)")
    time_budget_ms: float = Field(1000.0, gt=0, description="per program and frame, tool time included")
    memory_budget_mb: float = Field(1024.0, gt=0, description="growth of the worker's address space allowed")
    hard_timeout_s: float = Field(1.0, gt=0, description="grace after the time budget before the worker is killed")
    max_print_lines: int = Field(50, ge=0, description="captured print lines kept per run")
    max_candidates: int = Field(100, ge=1, description="a program returning more in one frame is an error")
    trace: bool = Field(False, description="record every tool call and its result in ExecResult.calls (debugging)")
    confine: bool = Field(True, description="the worker gives up writing files, sockets and new processes "
                                           "(seccomp) where the kernel allows; README, 'The sandbox'")
    prefetch: bool = Field(True, description="the next frame reaches the worker while it still runs this one, so "
                           "that tools which can (CarNet) start on it early; results are the same either way")


# ------------------------------------------------------------------------------ the executor

#: Seconds between repeated SIGALRMs once the time budget is spent (the first one may land inside a tool).
ALARM_REPEAT_S = 0.05
#: Characters kept of one captured print line.
MAX_PRINT_CHARS = 500
#: Characters kept of an error message.
MAX_MESSAGE_CHARS = 500
#: `reprlib` limits for the arguments of an exception whose message is not one string.
MESSAGE_REPR_LIMITS = {"maxstring": 300, "maxother": 200, "maxlist": 6, "maxtuple": 6, "maxdict": 6, "maxlevel": 3}
#: Items a list (tuple, set, dict) argument of a tool call may hold: a shared tool's time is bounded by its inputs.
MAX_TOOL_ITEMS = 256
#: Depth samples a returned candidate's point may carry (as many as the projection tools keep).
MAX_POINT_SAMPLES = 256
#: Bytes of one pickled answer from the worker (a result, in practice); larger is that program's error.
MAX_RESULT_BYTES = 2 * 2**20
#: The same with `trace` on (tool calls carry frames and their results).
MAX_TRACE_BYTES = 512 * 2**20
#: After a frame, a worker whose address space stays this fraction of the memory budget above its start is replaced.
MEMORY_HIGH_FRACTION = 0.5
#: Timed steps of a trial run (compiling the program, then one run), each under the time budget.
TRIAL_STEPS = 2

# -------------------------------------------------------------------------------- the worker

#: The environment variable that carries the socket's authentication key (hex) to a new worker.
KEY_ENV = "NEUSIS_SANDBOX_KEY"

#: Size (width, height) of the synthetic frame the worker warms its tools up on before capping its memory.
WARM_UP_FRAME = (320, 240)
#: Seconds the parent waits for a new worker to connect, and again for it to build and warm up its tools.
WORKER_START_TIMEOUT_S = 120.0
#: Seconds a restarted worker gets to load the programs of the worker it replaces.
RELOAD_TIMEOUT_S = 60.0
#: Seconds the parent waits for the worker to confirm a reset.
RESET_TIMEOUT_S = 30.0
#: Seconds a worker asked to stop gets to exit before it is killed.
STOP_GRACE_S = 2.0
#: Seconds to wait for a killed worker to be reaped.
KILL_WAIT_S = 5.0
#: Bytes the parent accepts beyond MAX_RESULT_BYTES (the message's head); more means the worker did not check.
WIRE_SLACK_BYTES = 64 * 2**10
