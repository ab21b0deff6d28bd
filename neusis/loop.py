"""The mission loop: `MissionLoop(env, assemble, observers)` owns simulated time and nothing else.

    frame  = env.step(command)                  the environment is the only door to a world
    obs    = agent.grid.process(frame)          programs in the sandbox, tools shared per frame
    new    = agent.world_model.update(obs)      filtering, beliefs, online reports
    every observer sees the tick                events, reports, metrics, pictures, progress
    if a trigger fires (plan done, EOI reported, belief changed): command = agent.planner.plan(state)

With a `Rewindable` environment (the built-in simulator) the next step and frame are made in a
background thread while GRiD and the world model work on this frame, assuming the command stays, and
GRiD's programs start on that next frame in the sandbox worker while the world model updates on this
one (`Grid.run_ahead`); the worker has the next frame even earlier, while this frame's programs still
run, so that CarNet starts on it (`Grid.prefetch`). A new plan rewinds that step and undoes GRiD's run,
tool state included, so the flight and every result are those made without it (`LoopSettings.step_ahead`).

Observers are composed around the loop (as Gymnasium composes wrappers around an Env): behaviour
is added by adding one, never by a flag in here. They receive immutable values and may not change
what the agent sees.
"""

from __future__ import annotations

import sys
import threading
import time
from concurrent import futures
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from grid import FrameObservations, Grid
from mission.frame import Frame, Pose
from mission.schema import Scenario
from sim import Environment, FlyPath, Hover, Rewindable, StepResult
from snac import BELIEF_CHANGED, EOI_REPORTED, PLAN_DONE, START, Plan, PlanningState
from worldmodel import AOIBeliefs, Report, WorldModel

from .process_usage import cpu_seconds, mission_cpu_s, mission_peak_rss_mb

if TYPE_CHECKING:
    from .agent import Agent

#: Components of the per-tick timing breakdown.
COMPONENTS = ("render", "tools", "sandbox", "world_model", "planning")

AgentFactory = Callable[[Scenario, Environment], "Agent"]  # (quoted: a type alias is evaluated)


@dataclass(frozen=True)
class LoopSettings:
    """How the loop runs a mission: camera rate, flight speed, and whether it ends when the world model is
    confident of every EOI's report (`WorldModel.confident`)."""

    camera_hz: float = 2.0
    speed_mps: float = 10.0
    stop_when_all_reported: bool = True
    step_ahead: bool = True  # with a `Rewindable` environment: the next frame renders, and GRiD starts on it, ahead


@dataclass(frozen=True)
class _Ahead:
    """The next tick's step and frame, being made in the background from the state at `checkpoint` (time `t`)."""

    checkpoint: object
    t: float
    step: futures.Future[tuple[StepResult, Frame, float]]
    grid: Grid | None = None  # GRiD started on the frame too (`Grid.run_ahead`): undone with the step


@dataclass(frozen=True)
class RunStart:
    """The mission as it starts: the scenario, the assembled agent, the UAV's pose and the first plan."""

    scenario: Scenario
    agent: Agent
    pose: Pose
    plan: Plan
    seconds: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Planned:
    """A new plan at simulated time t, made because of `trigger` (a name from `snac.TRIGGERS`)."""

    t: float
    plan: Plan
    trigger: str
    seconds: float = 0.0


@dataclass(frozen=True)
class Tick:
    """One camera tick: the step (pose, KOZ events, collisions), the frame, GRiD's observations, the online
    reports it caused, the world model after it, and the wall time of each component (s)."""

    step: StepResult
    frame: Frame
    observations: FrameObservations
    reports: tuple[Report, ...]
    world_model: WorldModel
    seconds: Mapping[str, float]
    grid_s: float


@dataclass(frozen=True)
class RunEnd:
    """How the mission ended: status (time_limit, all_reported: every EOI reported with confidence, interrupted,
    error), why, at which simulated time, after how many frames, with which reports (online: every report made,
    withdrawn ones included; withdrawn: the withdrawals); `loop_s` is the wall time of the frame loop alone."""

    scenario: Scenario
    status: str
    reason: str | None
    error: str | None
    t: float
    frames: int
    online: tuple[Report, ...]
    offline: tuple[Report, ...]
    loop_s: float
    agent: Agent | None
    withdrawn: tuple[Report, ...] = ()
    peak_rss_mb: Mapping[str, float | None] = field(default_factory=dict)
    """Peak resident memory (MiB) of this process, the sandbox worker and both, read as the mission ended."""
    cpu_s: Mapping[str, float | None] = field(default_factory=dict)
    """CPU seconds of this process (since the mission began), the sandbox worker, both, and the kernel's part,
    read as the mission ended."""


@runtime_checkable
class Observer(Protocol):
    """Something composed around the loop; it sees every start, tick, plan and end, in that order."""

    def on_start(self, start: RunStart) -> None: ...

    def on_tick(self, tick: Tick) -> None: ...

    def on_plan(self, planned: Planned) -> None: ...

    def on_end(self, end: RunEnd) -> None: ...


class LoopObserver:
    """A convenient base: every hook does nothing, so an observer overrides only what it needs."""

    def on_start(self, start: RunStart) -> None:
        """The mission starts (the first plan is already commanded)."""

    def on_tick(self, tick: Tick) -> None:
        """One camera tick was processed."""

    def on_plan(self, planned: Planned) -> None:
        """A new plan was commanded."""

    def on_end(self, end: RunEnd) -> None:
        """The mission ended (always called, also after an error or an interruption); the agent's sandbox is
        stopping meanwhile, so `end.agent` is for reading (no programs run any more)."""


class MissionLoop:
    """Runs one mission: reset the environment, assemble the agent, tick until the time limit, a stop
    request, or (optionally) every EOI reported; observers see everything and `run` returns the end."""

    def __init__(self, env: Environment, assemble: AgentFactory, observers: Sequence[Observer] = (),
                 settings: LoopSettings = LoopSettings(), should_stop: Callable[[], str | None] | None = None) -> None:
        self.env = env
        self.assemble = assemble
        self.observers = tuple(observers)
        self.settings = settings
        self._should_stop = should_stop
        self._last_beliefs: AOIBeliefs | None = None
        self._frames = 0
        self._hovering = False  # the last plan was empty: `plan_done` does not ask again
        self._pool: futures.ThreadPoolExecutor | None = None  # steps ahead, during `run`

    # ----------------------------------------------------------------------------------- helpers
    def _time(self) -> float:
        """Simulated time, 0 when the environment never started."""
        try:
            return float(self.env.time_s)
        except Exception:  # noqa: BLE001 - not reset yet
            return 0.0

    def _stop_reason(self) -> str | None:
        return self._should_stop() if self._should_stop is not None else None

    def _state(self, agent: Agent, scenario: Scenario, position: tuple[float, float], trigger: str,
               beliefs: AOIBeliefs | None = None) -> PlanningState:
        wm = agent.world_model
        t = self._time()
        beliefs = beliefs if beliefs is not None else wm.belief_map()
        self._last_beliefs = beliefs
        return PlanningState(t, float(scenario.mission.time_limit_s) - t, position, self.settings.speed_mps,
                             scenario.mission, beliefs, wm.coverage.snapshot(), tuple(wm.settled.values()),
                             agent.navigator, trigger, wm.residual())

    def _plan(self, agent: Agent, scenario: Scenario, position: tuple[float, float], trigger: str,
              beliefs: AOIBeliefs | None = None) -> Plan:
        plan = agent.planner.plan(self._state(agent, scenario, position, trigger, beliefs))
        self._hovering = not plan.waypoints
        if plan.waypoints:
            self.env.command(FlyPath(waypoints=tuple(plan.waypoints), speed_mps=self.settings.speed_mps))
        else:
            self.env.command(Hover())
        return plan

    def _trigger(self, agent: Agent, step: StepResult,
                 reports: Sequence[Report]) -> tuple[str | None, AOIBeliefs | None]:
        """The first trigger, of those the planner asks for, that fires now (and the belief map, when it
        was computed to decide)."""
        want = agent.planner.triggers
        if want.plan_done and step.idle and not self._hovering:
            return PLAN_DONE, None
        if want.eoi_reported and reports:
            return EOI_REPORTED, None
        if want.belief_change is not None:
            beliefs = agent.world_model.belief_map()
            if beliefs.max_change(self._last_beliefs) > want.belief_change:
                return BELIEF_CHANGED, beliefs
        return None, None

    # --------------------------------------------------------------------------------------- run
    def _begin(self, scenario: Scenario) -> tuple[Agent, RunStart]:
        """Reset the environment, assemble the agent, command the first plan."""
        m = scenario.mission
        t0 = time.perf_counter()
        self.env.reset(scenario)
        render_s = time.perf_counter() - t0
        agent = self.assemble(scenario, self.env)
        t0 = time.perf_counter()
        plan = self._plan(agent, scenario, (m.start.x, m.start.y), START)
        seconds = {"render": render_s, "planning": agent.setup_s.get("planning", 0.0) + time.perf_counter() - t0}
        return agent, RunStart(scenario, agent, self.env.pose(), plan, seconds)

    def _step(self, dt: float, limit_s: float) -> tuple[StepResult, Frame, float]:
        """Advance by one camera period (never past the limit) and render: the step, the frame, the wall time."""
        t0 = time.perf_counter()
        step = self.env.step(min(dt, limit_s - self.env.time_s))
        return step, self.env.frame(), time.perf_counter() - t0

    def _ahead(self, dt: float, limit_s: float) -> _Ahead | None:
        """Start the next tick's step and frame in the background (the environment can rewind, a tick is left)."""
        if self._pool is None or self.env.time_s + 1e-9 >= limit_s:
            return None
        assert isinstance(self.env, Rewindable)
        checkpoint = self.env.checkpoint()
        return _Ahead(checkpoint, self.env.time_s, self._pool.submit(self._step, dt, limit_s))

    def _rewind(self, ahead: _Ahead | None) -> None:
        """Undo a step made ahead (it assumed the command would not change): wait for it, restore the state."""
        if ahead is not None:
            if ahead.grid is not None:
                ahead.grid.discard()
            futures.wait([ahead.step])
            self.env.restore(ahead.checkpoint)

    @staticmethod
    def _prefetch(agent: Agent, running: bool, ahead: _Ahead | None) -> None:
        """Hand GRiD's tools the frame made ahead, once it is rendered, while the sandbox worker still runs this
        frame's programs (`Grid.prefetch`: CarNet starts on it early; no result changes). Only when this frame
        already runs in the worker (`running`) and its tools can use the frame: else waiting for the render
        would only hold this frame back."""
        if ahead is None or not running or not agent.grid.can_prefetch:
            return
        try:
            _, frame, _ = ahead.step.result()
        except Exception:  # noqa: BLE001 - the tick that takes the step makes it again, and shows the error
            return
        agent.grid.prefetch(frame)

    @staticmethod
    def _grid_ahead(agent: Agent, ahead: _Ahead | None) -> _Ahead | None:
        """Start GRiD on the frame made ahead, once it is rendered: the sandbox worker runs its programs
        while the world model updates on this frame (a new plan discards them with the step)."""
        if ahead is None:
            return None
        try:
            _, frame, _ = ahead.step.result()
        except Exception:  # noqa: BLE001 - the tick that takes the step makes it again, and shows the error
            return ahead
        return replace(ahead, grid=agent.grid) if agent.grid.run_ahead(frame) else ahead

    def _tick(self, agent: Agent, dt: float, limit_s: float, ahead: _Ahead | None) -> tuple[Tick, _Ahead | None]:
        """One camera tick (the step made ahead, if any, else one now); GRiD and the world model on its frame,
        with the next tick's step and frame made ahead meanwhile."""
        made = None
        if ahead is not None:
            try:
                made = ahead.step.result()
            except Exception:  # noqa: BLE001 - made again below, where the error shows as it would have
                self._rewind(ahead)
        running = made is not None and ahead is not None and ahead.grid is not None  # GRiD started on it
        step, frame, render_s = made if made is not None else self._step(dt, limit_s)
        self._frames += 1
        t1 = time.perf_counter()
        following = self._ahead(dt, limit_s)
        try:
            self._prefetch(agent, running, following)
            fo = agent.grid.process(frame)
            t2 = time.perf_counter()
            following = self._grid_ahead(agent, following)
            t2w = time.perf_counter()
            wm = agent.world_model
            reports = wm.update(fo, wm.coverage.cells_seen_in(frame))
            t3 = time.perf_counter()
        except BaseException:
            self._rewind(following)
            raise
        inner = sum(fo.program_seconds.values())
        return Tick(step, frame, fo, tuple(reports), wm,
                    {"render": render_s, "tools": inner, "sandbox": max(t2 - t1 - inner, 0.0) + t2w - t2,
                     "world_model": t3 - t2w},
                    t2 - t1), following

    def run(self, scenario: Scenario) -> RunEnd:
        """Fly the mission; every observer's `on_end` runs whatever happened."""
        m = scenario.mission
        agent: Agent | None = None
        status, error, reason = "running", None, None
        self._frames, loop_s = 0, 0.0
        self._hovering = False
        cpu_at_start = cpu_seconds()
        try:
            agent, start = self._begin(scenario)
            for o in self.observers:
                o.on_start(start)
            dt = 1.0 / self.settings.camera_hz
            loop_start = time.perf_counter()
            ahead: _Ahead | None = None  # a step ahead exists only while a tick is left before the limit
            self._pool = (futures.ThreadPoolExecutor(1, thread_name_prefix="neusis-step-ahead")
                          if self.settings.step_ahead and isinstance(self.env, Rewindable) else None)
            try:
                while ahead is not None or self.env.time_s + 1e-9 < m.time_limit_s:
                    reason = self._stop_reason()
                    if reason is not None:
                        break
                    current, ahead = ahead, None  # consumed by the tick (or rewound by it when it fails)
                    tick, ahead = self._tick(agent, dt, m.time_limit_s, current)
                    for o in self.observers:
                        o.on_tick(tick)
                    if self.settings.stop_when_all_reported and agent.world_model.confident(idle=self._hovering):
                        status = "all_reported"
                        break
                    trigger, beliefs = self._trigger(agent, tick.step, tick.reports)
                    if trigger is not None:
                        self._rewind(ahead)  # the step ahead flew the old command
                        ahead = None
                        t0 = time.perf_counter()
                        plan = self._plan(agent, scenario, (tick.step.pose.x, tick.step.pose.y), trigger, beliefs)
                        planned = Planned(self.env.time_s, plan, trigger, time.perf_counter() - t0)
                        for o in self.observers:
                            o.on_plan(planned)
                    loop_s = time.perf_counter() - loop_start
            finally:
                self._rewind(ahead)  # never taken: the world is where the last tick left it
                if self._pool is not None:
                    self._pool.shutdown()
                    self._pool = None
            if status == "running":
                status = "interrupted" if reason is not None else "time_limit"
        except Exception as exc:  # noqa: BLE001 - the observers must say what happened
            status, error = "error", f"{type(exc).__name__}: {exc}"
        except KeyboardInterrupt:  # a second signal, or a tick past the stop deadline: stop now, mid-step
            status = "interrupted"
            reason = reason or self._stop_reason() or "SIGINT"
        wm = agent.world_model if agent is not None else None
        try:
            offline = self._offline(wm)
        except KeyboardInterrupt:  # stopped while the offline reports were made: the run's files still get written
            status, offline = ("interrupted" if status != "error" else status), ()
            reason = reason or self._stop_reason() or "SIGINT"
        end = RunEnd(scenario, status, reason, error, self._time(), self._frames,
                     tuple(wm.online) if wm is not None else (), offline, loop_s, agent,
                     tuple(wm.withdrawn) if wm is not None else (),
                     mission_peak_rss_mb(worker := agent.grid.sandbox.worker_pid if agent is not None else None),
                     mission_cpu_s(worker, cpu_at_start))
        closing = _close_in_background(agent) if agent is not None else None  # stops while the files are written
        try:
            notify_end(self.observers, end)
        finally:
            if closing is not None:
                closing.join()
        return end

    @staticmethod
    def _offline(wm: WorldModel | None) -> tuple[Report, ...]:
        if wm is None:
            return ()
        try:
            return tuple(wm.offline_reports())
        except Exception as exc:  # noqa: BLE001 - the online reports and the run files still count
            print(f"neusis: warning: no offline reports: {type(exc).__name__}: {exc}", file=sys.stderr)
            return ()


def _close_in_background(agent: Agent) -> threading.Thread:
    """Stop the agent's sandbox worker in a thread (it waits for the worker to exit); join it to be sure it did."""
    def close() -> None:
        try:
            agent.close()
        except Exception as exc:  # noqa: BLE001 - the run's files matter more than a worker that will not stop
            print(f"neusis: warning: the sandbox did not stop cleanly: {type(exc).__name__}: {exc}", file=sys.stderr)

    thread = threading.Thread(target=close, name="neusis-agent-close")
    thread.start()
    return thread


def notify_end(observers: Sequence[Observer], end: RunEnd) -> None:
    """Tell every observer the run ended; one that fails is reported and the others still run."""
    for o in observers:
        try:
            o.on_end(end)
        except Exception as exc:  # noqa: BLE001 - one observer must never cost the others their files
            print(f"neusis: warning: {type(o).__name__} failed at the end of the run: {type(exc).__name__}: {exc}",
                  file=sys.stderr)
