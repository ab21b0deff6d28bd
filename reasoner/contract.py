"""The program contract: what a reasoner program may use and what it must provide, in one object.

The validator's allow-list (`validate.py`), the program's globals (`executor.py`), the trial-run
doubles (`doubles.py`) and the contract text of the system prompt (`prompts.py`) are all generated
from a `ProgramContract`; nothing else lists these names.
"""

from __future__ import annotations

import builtins
import hashlib
import inspect
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from tools.registry import Registry, ToolSpec
from tools.types import Detection, Mask, Point3D, ScoredLabels, Track

from .program import ENTRY, ENTRY_ARGS, Candidate


class ToolError(Exception):
    """A tool rejected its arguments or failed; programs may catch it (`except ToolError:`)."""


@dataclass(frozen=True)
class ProgramContract:
    """The names a program may use besides its own, its entry function and result, and the tools' signatures."""

    registry: Registry = field(default_factory=Registry)
    """The tools a program may call, with their signatures and docstrings (the tool API in `tools/`)."""
    entry: str = ENTRY
    entry_args: tuple[str, ...] = ENTRY_ARGS
    result: type = Candidate
    """A program returns a list of these."""
    builtins: tuple[str, ...] = (
        "abs", "all", "any", "bool", "dict", "divmod", "enumerate", "filter", "float", "frozenset", "int",
        "isinstance", "len", "list", "map", "max", "min", "pow", "print", "range", "reversed", "round", "set",
        "sorted", "str", "sum", "tuple", "zip",
    )
    """Builtins a program may use (all pure; `print` is captured by the executor)."""
    exceptions: tuple[type[Exception], ...] = (
        Exception, ValueError, KeyError, IndexError, TypeError, ZeroDivisionError, ArithmeticError, LookupError,
        RuntimeError, ToolError,
    )
    """Exception types a program may catch or raise."""
    types: tuple[type, ...] = (Candidate, Detection, Mask, Point3D, ScoredLabels, Track)
    """Types a program may name (constructors and isinstance checks)."""
    forbidden_attributes: frozenset[str] = frozenset({
        "gi_frame", "gi_code", "gi_yieldfrom", "cr_frame", "cr_code", "cr_await", "ag_frame", "ag_code", "f_globals",
        "f_locals", "f_builtins", "f_back", "f_code", "f_trace", "tb_frame", "tb_next", "co_code", "co_consts",
        "func_globals", "func_code", "mro", "format", "format_map", "tofile", "dump", "dumps", "ctypes", "load",
        "save", "fromfile", "memmap", "setflags", "flags", "base", "data", "put", "itemset", "resize",
        "with_traceback", "register", "system", "popen", "modules", "builtins", "globals", "locals", "vars",
        "getattr", "setattr", "delattr", "exec", "eval", "compile", "open", "read", "write", "__import__",
    })
    """Attributes that reach interpreter internals or the file system even without underscores."""

    def __post_init__(self) -> None:
        unknown = [n for n in self.builtins if not callable(getattr(builtins, n, None))]
        if unknown:
            raise ValueError(f"not builtins: {', '.join(unknown)}")

    def for_registry(self, registry: Registry) -> "ProgramContract":
        """This contract with the tools of `registry`."""
        return replace(self, registry=registry)

    # ------------------------------------------------------------------------------------ names
    @property
    def tools(self) -> Mapping[str, ToolSpec]:
        return self.registry.tools

    @property
    def tool_names(self) -> tuple[str, ...]:
        return tuple(sorted(self.registry.tools))

    @property
    def exception_names(self) -> tuple[str, ...]:
        return tuple(e.__name__ for e in self.exceptions)

    @property
    def type_names(self) -> tuple[str, ...]:
        return tuple(t.__name__ for t in self.types)

    @property
    def names(self) -> frozenset[str]:
        """Every name a program may read besides its own and the tools: builtins, exceptions, types."""
        return frozenset(self.builtins) | frozenset(self.exception_names) | frozenset(self.type_names)

    # ---------------------------------------------------------------------------------- globals
    def program_globals(self, tools: Mapping[str, Callable[..., Any]], print_: Callable[..., None]) -> dict[str, Any]:
        """The globals a program runs in: the allowed builtins (`print` replaced by `print_`), exceptions, types, tools."""
        allowed: dict[str, Any] = {n: print_ if n == "print" else getattr(builtins, n) for n in self.builtins}
        allowed.update({e.__name__: e for e in self.exceptions})
        g: dict[str, Any] = {"__builtins__": allowed, "__name__": "program"}
        g.update(tools)
        g.update({t.__name__: t for t in self.types})
        return g

    # ----------------------------------------------------------------------------------- prompt
    def prompt_fields(self) -> dict[str, str]:
        """The contract as the system prompt's placeholders show it (`prompts/program_system.txt`)."""
        return {
            "api": self.registry.api_description(),
            "entry": f"def {self.entry}({', '.join(self.entry_args)}):",
            "result": f"a list of {self.result.__name__}",
            "result_signature": _constructor(self.result),
            "tools": ", ".join(self.tool_names),
            "types": ", ".join(self.type_names),
            "exceptions": ", ".join(self.exception_names),
            "builtins": ", ".join(self.builtins),
            "forbidden_attributes": ", ".join(sorted(self.forbidden_attributes)),
        }

    def api_hash(self) -> str:
        """Content hash of the contract as the prompt shows it, tool API included (part of the program-cache key)."""
        return hashlib.sha256(json.dumps(self.prompt_fields(), sort_keys=True).encode()).hexdigest()[:16]


def _constructor(cls: type) -> str:
    """`Name(a, b, c=None)`: how a program calls a type's constructor."""
    params = inspect.signature(cls).parameters.values()
    return f"{cls.__name__}({', '.join(p.name if p.default is p.empty else f'{p.name}={p.default!r}' for p in params)})"


#: The contract every program is held to; `PROGRAM_CONTRACT.for_registry(registry)` adds the tools.
PROGRAM_CONTRACT = ProgramContract()
