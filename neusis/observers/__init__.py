"""Observers of the mission loop: the run directory's files, the pictures and the progress bar, plus a registry.

The runner composes the standard ones (`standard_observers`); a user's own observer is a factory
marked `@observer("name")` in a module named in the configuration's `plugins`, and switched on by
listing its name in `observers`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO, TypeVar

from mission.plugins import Plugins, plugin
from mission.schema import Scenario

if TYPE_CHECKING:
    from ..loop import Observer
    from ..run_config import RunConfig

F = TypeVar("F", bound=Callable[..., Any])

#: Modules scanned for observers by default.
OBSERVER_MODULES = ("neusis.observers",)


@dataclass(frozen=True)
class ObserverContext:
    """What an observer factory receives: the run directory, the configuration and the scenario."""

    out: Path
    config: "RunConfig"
    scenario: Scenario


def observer(name: str) -> Callable[[F], F]:
    """Mark `factory(context: ObserverContext) -> Observer` as the observer called `name`."""
    return plugin("observer", name)


def observers(extra: Iterable[str] = ()) -> Plugins:
    """The registered observers in neusis/observers/ and in the `extra` modules."""
    return Plugins.discover("observer", (*OBSERVER_MODULES, *extra))


def standard_observers(context: ObserverContext, progress: TextIO | None = None) -> list["Observer"]:
    """The observers of every run, in the order they finish: the progress bar (its last newline), then
    report.json, metrics.json, eois.json (where the mission lost each EOI), events.jsonl, trajectory.png and
    frames.png."""
    from .eoi_trace import EOITraceObserver
    from .events import EventLogObserver
    from .metrics import MetricsObserver
    from .pictures import ContactSheet, TrajectoryPicture
    from .progress import ProgressBar
    from .reports import ReportWriter

    metrics = MetricsObserver(context.out / "metrics.json", context.config.name, context.config.speed_mps)
    out: list[Observer] = [ProgressBar(progress)] if progress is not None else []
    out += [ReportWriter(context.out / "report.json", context.config.name), metrics,
            EOITraceObserver(context.out / "eois.json", context.config.worldmodel.report_threshold),
            EventLogObserver(context.out / "events.jsonl", context.config.name),
            TrajectoryPicture(context.out / "trajectory.png", context.config.name, metrics),
            ContactSheet(context.out / "frames.png", context.config.worldmodel.report_threshold)]
    return out


__all__ = ["OBSERVER_MODULES", "ObserverContext", "observer", "observers", "standard_observers"]
