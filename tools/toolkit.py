"""Binding tools to backends: a `ToolConfig` picks one backend per tool; a `Toolkit` holds them."""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from mission.frame import Frame

from .registry import BackendSpec, Registry, RegistryError

#: Where the shipped perception weights live.
WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
#: The shipped CarNet weights (a file name in WEIGHTS_DIR).
CARNET_WEIGHTS = "carnet.pt"
#: CarNet with the light mask head (`tools.carnet.model.MASK_HEADS`) on the shipped backbone, in WEIGHTS_DIR.
LIGHTMASK_WEIGHTS = "carnet.lightmask.pt"


def weights_file(name: str, weights_dir: Path = WEIGHTS_DIR) -> Path:
    """A weights option as a path: a file name in `weights_dir`, or an absolute path as given."""
    path = Path(name)
    return path if path.is_absolute() else weights_dir / path


def int8_file(weights: Path) -> Path:
    """Where the int8 form of a weights file lives: `NAME.int8.pt` beside `NAME.pt`."""
    return weights.with_name(f"{weights.stem}.int8.pt")


def calibration_beside(weights: Path) -> Path:
    """The attribute calibration that belongs to a weights file: beside it, `NAME.confusion.json`."""
    return weights.with_suffix(".confusion.json")


@dataclass(frozen=True)
class ObjectInfo:
    """Ground truth about one segmentation id, for oracle backends only."""

    name: str
    kind: str
    car_type: str | None = None
    car_color: str | None = None


@dataclass(frozen=True)
class ToolResources:
    """What backends may need beyond their options: ground truth (oracles) and model locations."""

    objects: Mapping[int, ObjectInfo] = field(default_factory=dict)
    weights_dir: Path = WEIGHTS_DIR
    checkpoint_dir: Path | None = None
    device: str = "cpu"
    shared: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    """A store the backends of one Toolkit share (e.g. one loaded network for find, segment, classify)."""


class ToolConfig(BaseModel):
    """Which backend implements each tool, and the backends' options."""

    model_config = ConfigDict(extra="forbid")

    backends: dict[str, str] = Field(default_factory=dict, description="tool name -> backend name")
    options: dict[str, dict[str, Any]] = Field(default_factory=dict, description="'tool/backend' -> options")
    modules: list[str] = Field(default_factory=list, description="extra modules with tools or backends")


def _check_signature(tool_func: Callable[..., Any], impl: Callable[..., Any], where: str) -> None:
    want = list(inspect.signature(tool_func).parameters)
    got = list(inspect.signature(impl).parameters)
    if got != want:
        raise RegistryError(f"backend {where} takes ({', '.join(got)}) but the tool takes ({', '.join(want)})")


def keeps_state(impl: object) -> bool:
    """A backend instance that keeps state across frames: it has `reset()` (a tracker)."""
    return callable(getattr(impl, "reset", None))


def stateful_backends_rewind(impl: object) -> bool:
    """A backend instance without state across frames, or one whose state can be saved and put back
    (`snapshot()`, `restore(state)`; `restore` copies the state and leaves it as it was, so one snapshot may be
    restored into several instances): what running a frame ahead and undoing it needs."""
    if not keeps_state(impl):
        return True
    return callable(getattr(impl, "snapshot", None)) and callable(getattr(impl, "restore", None))


def prefetches(impl: object) -> bool:
    """A backend instance with `prefetch(frame)`: work it can start on a frame before a program calls it, on a
    thread of its own, without changing what the tool returns for the frame (CarNet's network pass)."""
    return callable(getattr(impl, "prefetch", None))


class Toolkit:
    """The tools as programs call them: `toolkit.find(frame, "car")`, or `toolkit.namespace()`."""

    def __init__(self, config: ToolConfig | None = None, resources: ToolResources | None = None,
                 registry: Registry | None = None) -> None:
        self.config = config or ToolConfig()
        self.resources = resources or ToolResources()
        self.registry = registry or Registry.discover(extra=self.config.modules)
        unknown = sorted(set(self.config.backends) - set(self.registry.tools))
        if unknown:
            raise RegistryError(f"configuration names unknown tool(s): {', '.join(unknown)}; "
                                f"known: {', '.join(sorted(self.registry.tools))}")
        for key, raw in self.config.options.items():  # every option is checked, chosen backend or not
            tool_name, _, backend_name = key.partition("/")
            spec = self.registry.backends.get((tool_name, backend_name))
            if spec is None:
                raise RegistryError(f"options given for unknown backend '{key}' (write 'tool/backend')")
            if spec.options is None and raw:
                raise RegistryError(f"backend {key} takes no options, got {sorted(raw)}")
            if spec.options is not None:
                spec.options.model_validate(raw)
        self.choice: dict[str, str] = {}
        self._bound: dict[str, Callable[..., Any]] = {}
        for name, spec in self.registry.tools.items():
            chosen = self.config.backends.get(name, spec.default_backend)
            b = self.registry.backends.get((name, chosen))
            if b is None:
                raise RegistryError(f"tool '{name}' has no backend '{chosen}'; available: "
                                    f"{', '.join(self.registry.backend_names(name)) or 'none'}")
            self.choice[name] = chosen
            self._bound[name] = self._instantiate(b)

    def fresh(self, name: str) -> Callable[..., Any]:
        """A new instance of the backend bound to tool `name`, with its own state (e.g. a second tracker)."""
        if name not in self.choice:
            raise AttributeError(f"no tool named '{name}'")
        return self._instantiate(self.registry.backends[(name, self.choice[name])])

    def _instantiate(self, b: BackendSpec) -> Callable[..., Any]:
        key = f"{b.tool}/{b.name}"
        raw = self.config.options.get(key, {})
        options = b.options.model_validate(raw) if b.options is not None else None
        tool_func = self.registry.tools[b.tool].func
        if b.is_class:
            impl = b.impl(options, self.resources)
            _check_signature(tool_func, impl.__call__, key)
            return impl
        _check_signature(tool_func, b.impl, key)
        return b.impl

    def __getattr__(self, name: str) -> Callable[..., Any]:
        bound = self.__dict__.get("_bound", {})
        if name in bound:
            return bound[name]
        raise AttributeError(f"no tool named '{name}'")

    def namespace(self) -> dict[str, Callable[..., Any]]:
        """Every tool by name, bound to its backend: what a generated program may call."""
        return dict(self._bound)

    @property
    def prefetching(self) -> bool:
        """Whether any backend can start its work on a frame early (`prefetches`)."""
        return any(prefetches(impl) for impl in self._bound.values())

    def prefetch(self, frame: Frame) -> bool:
        """Let every backend that can (`prefetches`) start its work on a frame that programs will get next;
        whether any did."""
        started = [impl for impl in self._bound.values() if prefetches(impl)]
        for impl in started:
            impl.prefetch(frame)  # type: ignore[attr-defined]
        return bool(started)

    def reset(self) -> None:
        """Forget per-mission state (tracks) in every backend that keeps some."""
        for impl in self._bound.values():
            if keeps_state(impl):
                impl.reset()  # type: ignore[attr-defined]

    @property
    def rewindable(self) -> bool:
        """Whether `snapshot` and `restore` cover every backend's state: each one that keeps state (has `reset`)
        also has `snapshot()` and `restore(state)` (`stateful_backends_rewind`)."""
        return all(stateful_backends_rewind(impl) for impl in self._bound.values())

    def snapshot(self) -> dict[str, object]:
        """The per-mission state of every backend that keeps some, for `restore` (a frame run ahead is undone)."""
        return {name: impl.snapshot() for name, impl in self._bound.items() if keeps_state(impl)}  # type: ignore[attr-defined]

    def restore(self, state: dict[str, object]) -> None:
        """Put back the state `snapshot` took."""
        for name, saved in state.items():
            self._bound[name].restore(saved)

    def describe(self) -> str:
        """One line per tool: which backend implements it."""
        return "\n".join(f"{n}: {self.choice[n]}" for n in sorted(self.choice))
