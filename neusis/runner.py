"""The mission runner: assembles environment, agent and observers from a configuration and runs the loop.

`MissionRunner(scenario, config, out).run()` writes the run directory (scenario.json, config.json,
events.jsonl, report.json, metrics.json, trajectory.png, frames.png) and returns the metrics. The
loop itself is `neusis.loop.MissionLoop`; every file is an observer (`neusis.observers`). Ctrl-C or
SIGTERM ends the mission at the next tick with every file written; a second one stops at once.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

from mission import atomic_write_text, scenario_json
from mission.schema import Scenario
from sim import Environment

from .agent import assemble_agent, make_environment
from .loop import LoopSettings, MissionLoop, Observer, RunEnd, notify_end
from .observers import ObserverContext, observers, standard_observers
from .observers.metrics import MetricsObserver
from .run_config import RunConfig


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
        self._stop_reason: str | None = None

    # --------------------------------------------------------------------------------- signals
    def _install_signals(self) -> dict[int, Any]:
        if threading.current_thread() is not threading.main_thread():
            return {}
        old = {}

        def handler(signum: int, _frame: Any) -> None:
            if self._stop_reason is not None:  # a second signal: stop now, even in the middle of a step
                raise KeyboardInterrupt
            self._stop_reason = signal.Signals(signum).name

        for s in (signal.SIGINT, signal.SIGTERM):
            old[s] = signal.signal(s, handler)
        return old

    def _stopped(self) -> str | None:
        if self._stop_reason is None and self._external_stop is not None and self._external_stop():
            self._stop_reason = "stopped"
        return self._stop_reason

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
        observers = self.observers()
        metrics = next(o for o in observers if isinstance(o, MetricsObserver))
        old_signals = self._install_signals()
        env = self.env
        try:
            if env is None:
                env = make_environment(c)
            loop = MissionLoop(env, lambda s, e: assemble_agent(c, s, e, self.cache_dir, self.extra_modules),
                               observers, LoopSettings(c.camera_hz, c.speed_mps, c.stop_when_all_reported),
                               should_stop=self._stopped)
            loop.run(self.scenario)
        except Exception as exc:  # noqa: BLE001 - no environment: the run directory still says why
            notify_end(observers, RunEnd(self.scenario, "error", None, f"{type(exc).__name__}: {exc}", 0.0, 0, (), (),
                                         0.0, None))
        finally:
            for s, h in old_signals.items():
                signal.signal(s, h)
            if env is not None and self.env is None:
                env.close()
        if metrics.metrics is None:
            raise RuntimeError(f"{self.out / 'metrics.json'} could not be written (see the warning above)")
        return metrics.metrics
