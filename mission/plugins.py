"""Named extension points (planners, environments, observers): a decorator marks a factory, a table finds them.

Nothing is registered in a global table: `@plugin("planner", "lawnmower")` only marks the factory,
and `Plugins.discover("planner", modules)` scans modules (and the submodules of packages) for
marks of that kind, so a user's own file is just one more module name and two tables never
interfere (the tool registry in `tools.registry` works the same way).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

_MARK = "__neusis_plugins__"


class PluginError(ValueError):
    """A plugin module cannot be imported, two plugins share a name, or a name is unknown."""


@dataclass(frozen=True)
class PluginSpec:
    """One registered factory: its kind ("planner", ...), name, the callable and its one-line summary."""

    kind: str
    name: str
    factory: Callable[..., Any]
    module: str

    @property
    def summary(self) -> str:
        doc = inspect.getdoc(self.factory) or ""
        return doc.splitlines()[0] if doc else ""


def plugin(kind: str, name: str) -> Callable[[F], F]:
    """Mark a factory (function or class) as plugin `name` of `kind`; it needs a docstring."""
    if not name or not name.replace("-", "").replace("_", "").isalnum():
        raise PluginError(f"plugin name {name!r}: use letters, digits, '-' and '_'")

    def mark(obj: F) -> F:
        if not inspect.getdoc(obj):
            raise PluginError(f"{kind} '{name}' needs a docstring: it is what `--help` lists")
        marks = dict(getattr(obj, _MARK, {}))
        marks[kind] = name
        setattr(obj, _MARK, marks)
        return obj

    return mark


def import_modules(names: Iterable[str], what: str = "plugin",
                   error: type[Exception] = PluginError) -> list[ModuleType]:
    """The named modules and, for packages, every submodule (depth first, by name); a module that cannot
    be imported raises `error` naming it (as a `what` module)."""
    out = []
    for name in names:
        try:
            mod = importlib.import_module(name)
        except ImportError as exc:
            raise error(f"cannot import {what} module '{name}': {exc}") from exc
        out.append(mod)
        if hasattr(mod, "__path__"):
            for info in sorted(pkgutil.iter_modules(mod.__path__), key=lambda i: i.name):
                out += import_modules([f"{name}.{info.name}"], what, error)
    return out


@dataclass(frozen=True)
class Plugins:
    """The plugins of one kind found in a set of modules, by name."""

    kind: str
    specs: Mapping[str, PluginSpec] = field(default_factory=dict)

    @classmethod
    def discover(cls, kind: str, modules: Iterable[str]) -> "Plugins":
        """Scan modules (and the submodules of packages) for factories marked with this kind."""
        specs: dict[str, PluginSpec] = {}
        for mod in import_modules(dict.fromkeys(modules)):
            for value in vars(mod).values():
                marks = getattr(value, _MARK, None)
                if not isinstance(marks, dict) or kind not in marks:
                    continue
                name = marks[kind]
                if name in specs and specs[name].factory is not value:
                    raise PluginError(f"two {kind}s are named '{name}' (in {specs[name].module} and {mod.__name__})")
                specs.setdefault(name, PluginSpec(kind, name, value, getattr(value, "__module__", mod.__name__)))
        return cls(kind, dict(sorted(specs.items())))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.specs)

    def get(self, name: str) -> PluginSpec:
        """The plugin called `name`, or a PluginError that lists the ones that exist."""
        try:
            return self.specs[name]
        except KeyError:
            known = ", ".join(self.specs) or "none"
            raise PluginError(f"unknown {self.kind} {name!r}; {self.kind}s: {known}") from None

    def create(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Call the factory of `name` with the given arguments."""
        return self.get(name).factory(*args, **kwargs)
