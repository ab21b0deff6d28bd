"""The tool registry: tools are decorated, typed, documented functions; backends implement them.

Nothing is registered in a global table: the decorators only mark functions and classes, and a
`Registry` is built by scanning modules (`Registry.discover`), so two registries never interfere
and a plugin module is just another module name.
"""

from __future__ import annotations

import hashlib
import inspect
import textwrap
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, TypeVar, get_type_hints

from pydantic import BaseModel

from mission.plugins import import_modules

F = TypeVar("F", bound=Callable[..., Any])

_TOOL_MARK = "__neusis_tool__"
_BACKEND_MARK = "__neusis_backend__"

#: Modules scanned by default: the API and the built-in backends.
DEFAULT_MODULES = ("tools.api", "tools.backends")


class RegistryError(ValueError):
    """A tool or backend is declared wrongly, or a configuration names one that does not exist."""


@dataclass(frozen=True)
class ToolSpec:
    """A tool as programs see it: name, signature and docstring (and a body, for single-backend tools)."""

    name: str
    func: Callable[..., Any]
    default_backend: str
    implemented: bool

    @property
    def signature(self) -> inspect.Signature:
        return inspect.signature(self.func)

    @property
    def doc(self) -> str:
        return inspect.cleandoc(self.func.__doc__ or "")

    def describe(self) -> str:
        """Python source of the tool's interface: `def name(args) -> ret:` plus its docstring."""
        sig = _format_signature(self.func)
        doc = textwrap.indent(f'"""{self.doc}"""', "    ")
        return f"def {self.name}{sig}:\n{doc}"


@dataclass(frozen=True)
class BackendSpec:
    """An implementation of a tool: a function with the tool's signature, or a class built from options."""

    tool: str
    name: str
    impl: Callable[..., Any]
    options: type[BaseModel] | None
    is_class: bool

    @property
    def doc(self) -> str:
        return inspect.cleandoc(self.impl.__doc__ or "")


def _format_signature(func: Callable[..., Any]) -> str:
    hints = get_type_hints(func)
    parts = []
    for p in inspect.signature(func).parameters.values():
        ann = hints.get(p.name, p.annotation)
        text = p.name + (f": {_type_name(ann)}" if ann is not inspect.Parameter.empty else "")
        if p.default is not inspect.Parameter.empty:
            text += f" = {p.default!r}"
        parts.append(text)
    ret = hints.get("return", inspect.Signature.empty)
    return f"({', '.join(parts)})" + (f" -> {_type_name(ret)}" if ret is not inspect.Signature.empty else "")


def _type_name(t: Any) -> str:
    if isinstance(t, type):
        return t.__name__
    return str(t).replace("typing.", "").replace("tools.types.", "").replace("mission.frame.", "")


def tool(func: F | None = None, *, default: str = "builtin") -> Any:
    """Mark a function as a tool. Its body is the implementation (backend 'builtin'), unless
    `default` names the backend that implements it, in which case the body is only the contract."""

    def mark(f: F) -> F:
        if not f.__doc__:
            raise RegistryError(f"tool '{f.__name__}' needs a docstring: it is the tool's documentation")
        hints = get_type_hints(f)
        missing = [p for p in inspect.signature(f).parameters if p not in hints]
        if missing or "return" not in hints:
            raise RegistryError(f"tool '{f.__name__}' needs type hints on every parameter and its return "
                                f"(missing: {', '.join(missing + ([] if 'return' in hints else ['return']))})")
        setattr(f, _TOOL_MARK, ToolSpec(f.__name__, f, default, implemented=(default == "builtin")))
        return f

    return mark(func) if func is not None else mark


def backend(tool_name: str, name: str, options: type[BaseModel] | None = None) -> Callable[[F], F]:
    """Mark a function (same signature as the tool) or a class (`__init__(options, resources)`,
    `__call__` with the tool's signature) as backend `name` of tool `tool_name`."""

    def mark(obj: F) -> F:
        if not obj.__doc__:
            raise RegistryError(f"backend '{tool_name}/{name}' needs a docstring")
        setattr(obj, _BACKEND_MARK, BackendSpec(tool_name, name, obj, options, inspect.isclass(obj)))
        return obj

    return mark


def _modules(names: Iterable[str]) -> list[Any]:
    return import_modules(names, "tool", RegistryError)


@dataclass(frozen=True)
class Registry:
    """All tools and backends found in a set of modules."""

    tools: dict[str, ToolSpec] = field(default_factory=dict)
    backends: dict[tuple[str, str], BackendSpec] = field(default_factory=dict)

    @classmethod
    def discover(cls, modules: Iterable[str] = DEFAULT_MODULES, extra: Iterable[str] = ()) -> "Registry":
        """Scan modules (and the submodules of packages) for marked tools and backends."""
        tools: dict[str, ToolSpec] = {}
        backends: dict[tuple[str, str], BackendSpec] = {}
        for mod in _modules([*modules, *extra]):
            for value in vars(mod).values():
                spec = getattr(value, _TOOL_MARK, None)
                if isinstance(spec, ToolSpec) and tools.get(spec.name, spec).func is not spec.func:
                    raise RegistryError(f"two tools are named '{spec.name}'")
                if isinstance(spec, ToolSpec):
                    tools[spec.name] = spec
                b = getattr(value, _BACKEND_MARK, None)
                if isinstance(b, BackendSpec):
                    key = (b.tool, b.name)
                    if key in backends and backends[key].impl is not b.impl:
                        raise RegistryError(f"two backends are named '{b.tool}/{b.name}'")
                    backends[key] = b
        for (t, n) in backends:
            if t not in tools:
                raise RegistryError(f"backend '{t}/{n}' implements unknown tool '{t}'")
        for t in tools.values():
            if t.implemented:
                backends.setdefault((t.name, "builtin"), BackendSpec(t.name, "builtin", t.func, None, False))
        return cls(tools, backends)

    def backend_names(self, tool_name: str) -> list[str]:
        return sorted(n for (t, n) in self.backends if t == tool_name)

    def api_description(self, names: Iterable[str] | None = None) -> str:
        """The tools' interfaces as Python source, in name order: what the reasoner's prompt shows."""
        chosen = sorted(names) if names is not None else sorted(self.tools)
        return "\n\n".join(self.tools[n].describe() for n in chosen)

    def api_hash(self) -> str:
        """Content hash of the API description (part of the program-cache key)."""
        return hashlib.sha256(self.api_description().encode()).hexdigest()[:16]
