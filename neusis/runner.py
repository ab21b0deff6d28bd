"""The mission runner: assembles environment, agent and observers from a configuration and runs the loop.

`MissionRunner(scenario, config, out).run()` writes the run directory (scenario.json, config.json,
events.jsonl, report.json, metrics.json, trajectory.png, frames.png) and returns the metrics. The
loop itself is `neusis.loop.MissionLoop`; every file is an observer (`neusis.observers`). Ctrl-C or
SIGTERM ends the mission at the next tick with every file written; a tick that is still running
`STOP_DEADLINE_S` after the signal is interrupted (the run ends as interrupted, its files written);
a second signal stops at once. `prepare_run_dir` refuses to run into an earlier run's directory
unless asked to replace it.
"""

from __future__ import annotations

import _thread
import shutil
import signal
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from mission import atomic_write_text, scenario_json
from mission.schema import Scenario
from reasoner import WorkerLaunch
from sim import Environment

from .agent import assemble_agent, make_environment
from .arguments import SIGNAL_EXIT_BASE
from .loop import LoopObserver, LoopSettings, MissionLoop, Observer, RunEnd, notify_end
from .observers import ObserverContext, observers, standard_observers
from .observers.metrics import MetricsObserver
from .run_config import RunConfig

#: Seconds after the first SIGINT/SIGTERM before a tick that has not ended is interrupted (a normal tick
#: takes about 0.1 s); the rest of the stop, about 2 s in all, is for the final files (the trajectory
#: picture takes 1-2 s) while the sandbox worker stops.
STOP_DEADLINE_S = 0.5
#: Exit codes of a run that ended (time limit or every EOI reported), failed, or was stopped without a signal.
EXIT_OK, EXIT_ERROR, EXIT_STOPPED = 0, 1, SIGNAL_EXIT_BASE + signal.SIGINT
#: Files a run writes first: a directory holding one of them is a run directory (that `--force` may clear).
RUN_MARKERS = ("scenario.json", "config.json", "metrics.json", "events.jsonl")


class RunDirError(ValueError):
    """The run directory cannot be used: not empty (an earlier run) without `force`, or not a run directory."""


def prepare_run_dir(out: Path, force: bool = False, keep: Sequence[Path] = ()) -> None:
    """Make `out` an empty directory for a new run. A non-empty one is refused, unless `force`: then an
    earlier run's directory (one holding a `RUN_MARKERS` file) is emptied; anything else, or one holding
    a path of `keep` (the program cache), is still refused."""
    if out.exists() and not out.is_dir():
        raise RunDirError(f"--out {out}: is a file, not a directory")
    if not out.exists():
        out.mkdir(parents=True)
        return
    entries = sorted(out.iterdir())
    if not entries:
        return
    names = ", ".join(e.name for e in entries[:4]) + (", ..." if len(entries) > 4 else "")
    if not force:
        raise RunDirError(f"--out {out}: not empty ({names}); an earlier run's files would be mixed with this "
                          "run's: pass --force to replace them, or choose another directory")
    if not any((out / m).exists() for m in RUN_MARKERS):
        raise RunDirError(f"--out {out}: not a run directory (it holds {names} but none of {', '.join(RUN_MARKERS)}); "
                          "--force replaces only an earlier run: remove it yourself, or choose another directory")
    root = out.resolve()
    for k in keep:
        if k.resolve().is_relative_to(root):
            raise RunDirError(f"--out {out}: --force would delete {k}, which is inside it; choose another directory")
    for e in entries:
        if e.is_dir() and not e.is_symlink():
            shutil.rmtree(e)
        else:
            e.unlink()


class _StopRequest:
    """SIGINT/SIGTERM during a run: the first asks the loop to stop at its next tick and arms a deadline,
    after which the main thread is interrupted (SIGINT to it, so that a blocking call returns too); a
    second signal interrupts at once. Once the run is ending (`settle`), the deadline no longer fires."""

    def __init__(self, deadline_s: float) -> None:
        self.deadline_s = deadline_s
        self.signal: signal.Signals | None = None
        self._lock = threading.RLock()  # the handler may run while the main thread holds it (in settle)
        self._settled = False
        self._timer: threading.Timer | None = None
        self._main = threading.main_thread().ident

    def handler(self, signum: int, _frame: Any) -> None:
        if self.signal is not None:  # a second signal, or the deadline: stop now, even in the middle of a step
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum)
        with self._lock:
            if not self._settled:
                self._timer = threading.Timer(self.deadline_s, self._interrupt)
                self._timer.daemon = True
                self._timer.start()

    def _interrupt(self) -> None:
        with self._lock:
            if self._settled or self._main is None:
                return
            if hasattr(signal, "pthread_kill"):  # a real signal: a blocking call in the main thread returns too
                signal.pthread_kill(self._main, signal.SIGINT)
            else:
                _thread.interrupt_main()

    def settle(self) -> None:
        """The loop saw the stop (or the run is ending): no interruption from now on."""
        with self._lock:
            self._settled = True
            if self._timer is not None:
                self._timer.cancel()


class _Settle(LoopObserver):
    """First at the end of a run: from here on the final files are written without a deadline."""

    def __init__(self, stop: _StopRequest) -> None:
        self.stop = stop

    def on_end(self, end: RunEnd) -> None:
        self.stop.settle()


class MissionRunner:
    """One mission with one configuration; `run()` returns the metrics.

    `env` replaces the configured environment (the runner then does not close it); `extra_observers`
    are added after the standard and configured ones; `extra_modules` are scanned for planners."""

    def __init__(self, scenario: Scenario, config: RunConfig, out: Path, cache_dir: str | None = None,
                 progress: TextIO | None = None, should_stop: Callable[[], bool] | None = None, *,
                 env: Environment | None = None, extra_observers: Sequence[Observer] = (),
                 extra_modules: Sequence[str] = ()) -> None:
        self.scenario = scenario
        self.config = config
        self.out = out
        self.cache_dir = cache_dir
        self.progress = progress
        self.env = env
        self.extra_observers = tuple(extra_observers)
        self.extra_modules = tuple(extra_modules)
        self._external_stop = should_stop
        self._stop = _StopRequest(STOP_DEADLINE_S)
        self._stopped_by: str | None = None

    # --------------------------------------------------------------------------------- signals
    def _install_signals(self) -> dict[int, Any]:
        if threading.current_thread() is not threading.main_thread():
            return {}
        return {s: signal.signal(s, self._stop.handler) for s in (signal.SIGINT, signal.SIGTERM)}

    def _stopped(self) -> str | None:
        if self._stop.signal is not None:
            self._stop.settle()  # the loop stops at this tick: no need to interrupt it
            return self._stop.signal.name
        if self._external_stop is not None and self._external_stop():
            self._stopped_by = "stopped"
        return self._stopped_by

    @property
    def stop_signal(self) -> signal.Signals | None:
        """The signal that stopped the run, if one did."""
        return self._stop.signal

    def exit_code(self, metrics: dict[str, Any]) -> int:
        """0 for a run that ended, 1 for an error, 128 + the signal's number for one a signal interrupted."""
        if metrics.get("status") == "interrupted":
            return SIGNAL_EXIT_BASE + self._stop.signal if self._stop.signal is not None else EXIT_STOPPED
        return EXIT_ERROR if metrics.get("status") == "error" else EXIT_OK

    # ------------------------------------------------------------------------------------- run
    def observers(self) -> list[Observer]:
        """The standard observers, those the configuration names, then the extra ones."""
        context = ObserverContext(self.out, self.config, self.scenario)
        table = observers(self.config.plugins)
        return [*standard_observers(context, self.progress),
                *(table.create(name, context) for name in self.config.observers), *self.extra_observers]

    def run(self) -> dict[str, Any]:
        """Fly the mission; write the run directory; return the metrics."""
        c = self.config
        self.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.out / "scenario.json", scenario_json(self.scenario))
        atomic_write_text(self.out / "config.json", c.model_dump_json(indent=2) + "\n")
        observers = [_Settle(self._stop), *self.observers()]
        metrics = next(o for o in observers if isinstance(o, MetricsObserver))
        old_signals = self._install_signals()
        env = self.env
        # the sandbox's worker starts now, so that its imports overlap the environment's reset
        launch = WorkerLaunch() if c.sandbox.isolation == "process" else None
        try:
            if env is None:
                env = make_environment(c, self.scenario)
            loop = MissionLoop(env, lambda s, e: assemble_agent(c, s, e, self.cache_dir, self.extra_modules, launch),
                               observers, LoopSettings(c.camera_hz, c.speed_mps, c.stop_when_all_reported, c.step_ahead),
                               should_stop=self._stopped)
            loop.run(self.scenario)
        except Exception as exc:  # noqa: BLE001 - no environment: the run directory still says why
            self._end_unless_ended(observers, metrics, "error", f"{type(exc).__name__}: {exc}")
        except KeyboardInterrupt:  # stopped before the loop ran (or after it ended): the files still say so
            self._end_unless_ended(observers, metrics, "interrupted", None)
        finally:
            if launch is not None:
                launch.close()  # a worker the agent never adopted (adopted, it is the agent's to close)
            self._stop.settle()
            for s, h in old_signals.items():
                signal.signal(s, h)
            if env is not None and self.env is None:
                env.close()
        if metrics.metrics is None:
            raise RuntimeError(f"{self.out / 'metrics.json'} could not be written (see the warning above)")
        return metrics.metrics

    def _end_unless_ended(self, observers: Sequence[Observer], metrics: MetricsObserver, status: str,
                          error: str | None) -> None:
        """Tell the observers the run ended (status, error), unless the loop already did."""
        if metrics.metrics is not None:
            return
        reason = self._stop.signal.name if self._stop.signal is not None else None
        notify_end(observers, RunEnd(self.scenario, status, reason, error, 0.0, 0, (), (), 0.0, None))
