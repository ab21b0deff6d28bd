"""What crosses from the sandbox worker to the parent: pickles that may only name an allow-list of globals.

The worker pickles its answers with `dumps` (a function, class or module that is not on the list is
refused before anything is imported or written, and an answer over the size limit is refused), and
the parent unpickles them with `loads`, which resolves only the same globals: a worker that a
program had taken over could still not make the parent import or call anything else.
"""

from __future__ import annotations

import copyreg
import io
import pickle
from types import BuiltinFunctionType, FunctionType, MethodType, ModuleType
from typing import Any

import numpy as np

from mission.frame import CameraIntrinsics, CameraPose, Frame, Pose
from tools.types import Detection, Mask, Point3D, ScoredLabels, Track

from .confine import Confinement
from .executor import ExecResult, ToolCall
from .program import Candidate, ProgramError


class WireError(ValueError):
    """An answer that may not cross: it names a global off the list, or it is too large."""


def _qualified(obj: Any) -> tuple[str, str]:
    return (obj.__module__, obj.__qualname__)


#: The globals a worker's answer may name: the result types and what numpy and pickle need to rebuild them.
_ALLOWED_OBJECTS: tuple[Any, ...] = (
    ExecResult, ToolCall, ProgramError, Confinement, Candidate, Detection, Point3D, ScoredLabels, Mask, Track,
    Frame, Pose, CameraPose, CameraIntrinsics, np.ndarray, np.dtype, np.float64, np.float32, np.int64, np.int32,
    np.uint8, np.bool_, copyreg._reconstructor, copyreg.__newobj__, object,
)
_NUMPY_REBUILD = (("multiarray", "_reconstruct"), ("multiarray", "scalar"), ("numeric", "_frombuffer"))
ALLOWED_GLOBALS: frozenset[tuple[str, str]] = frozenset(
    {_qualified(o) for o in _ALLOWED_OBJECTS}
    | {(f"{p}.{m}", n) for p in ("numpy.core", "numpy._core") for m, n in _NUMPY_REBUILD}
)


class _Pickler(pickle.Pickler):
    def reducer_override(self, obj: Any) -> Any:
        if isinstance(obj, (FunctionType, BuiltinFunctionType, MethodType, ModuleType, type)):
            name = (str(getattr(obj, "__module__", "?")), str(getattr(obj, "__qualname__", type(obj).__name__)))
            if isinstance(obj, ModuleType) or name not in ALLOWED_GLOBALS:
                raise WireError(f"a {type(obj).__name__} ({'.'.join(name)}) cannot be part of a result")
        return NotImplemented


def dumps(value: Any, max_bytes: int) -> bytes:
    """Pickle an answer, refusing globals off the list and answers over `max_bytes`."""
    buf = io.BytesIO()
    _Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(value)
    if buf.tell() > max_bytes:
        raise WireError(f"the result is {buf.tell()} bytes (at most {max_bytes})")
    return buf.getvalue()


class _Unpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        if (module, name) not in ALLOWED_GLOBALS:
            raise WireError(f"the worker's answer names {module}.{name}, which may not cross")
        return super().find_class(module, name)


def loads(data: bytes) -> Any:
    """Unpickle an answer from the worker, resolving only the allowed globals."""
    return _Unpickler(io.BytesIO(data)).load()
