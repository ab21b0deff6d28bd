"""CarNet: the small simulator-trained network behind the default (neural) perception backends.

The names below load their module (and torch) on first use, so that importing `tools.carnet.errors`, as the
CLI and the registry's discovery do, costs no torch import (PEP 562)."""

from __future__ import annotations

import importlib
from typing import Any

#: Each exported name and the submodule that holds it.
_EXPORTS = {"CarNet": "model", "IN_CHANNELS": "model", "CarNetRuntime": "runtime", "Instance": "runtime",
            "load_runtime": "runtime", "network_input": "runtime", "WeightsError": "errors"}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
