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
    hard_timeout_s: float = Field(5.0, gt=0, description="grace after the budgets before the worker is killed")
    max_print_lines: int = Field(50, ge=0, description="captured print lines kept per run")
    max_candidates: int = Field(500, ge=1, description="a program returning more is an error")
    trace: bool = Field(False, description="record every tool call and its result in ExecResult.calls (debugging)")


# ------------------------------------------------------------------------------ the executor

#: Seconds between repeated SIGALRMs once the time budget is spent (the first one may land inside a tool).
ALARM_REPEAT_S = 0.05
#: Characters kept of one captured print line.
MAX_PRINT_CHARS = 500
#: Characters kept of an error message.
MAX_MESSAGE_CHARS = 500
#: `reprlib` limits for the arguments of an exception whose message is not one string.
MESSAGE_REPR_LIMITS = {"maxstring": 300, "maxother": 200, "maxlist": 6, "maxtuple": 6, "maxdict": 6, "maxlevel": 3}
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
#: Seconds to wait, after a worker fell silent, before telling a dead worker from a stuck one.
DEATH_CHECK_S = 0.05
