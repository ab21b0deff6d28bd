"""The planner registry: a planner is a factory marked `@planner("name")` that builds it from a `PlannerContext`.

Add one by writing a module with a marked factory and naming the module in the run configuration's
`plugins` (or putting it in `snac/`); `RunConfig.planner` then selects it by name.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

from mission.plugins import Plugins, plugin
from mission.schema import Mission

from .footprint import Footprint
from .navigation import Navigator

F = TypeVar("F", bound=Callable[..., Any])

#: Modules scanned for planners by default.
DEFAULT_MODULES = ("snac",)


@dataclass(frozen=True)
class PlannerContext:
    """What a planner factory receives: the mission, a navigator around its KOZs, the lawnmower's lane
    spacing (m), a seed for any randomness, the planner's options from the configuration and the camera's
    ground footprint (what the world model counts as seen)."""

    mission: Mission
    navigator: Navigator
    swath_m: float
    seed: int = 0
    options: Mapping[str, Any] = field(default_factory=dict)
    footprint: Footprint | None = None


def planner(name: str) -> Callable[[F], F]:
    """Mark `factory(context: PlannerContext) -> Planner` as the planner called `name`."""
    return plugin("planner", name)


def planners(extra: Iterable[str] = ()) -> Plugins:
    """The planners in snac/ and in the `extra` modules."""
    return Plugins.discover("planner", (*DEFAULT_MODULES, *extra))
