"""Contract doubles of the perception tools, for trial runs of a new program before a mission.

Each double binds and type-checks its arguments against the tool's signature in the tool API (the
contract's registry), then returns a well-typed, plausible value (two detections, box masks, uniform
labels, one track per detection, points on the ground), so that every branch of a typical program body
runs and name, type and return-value mistakes surface before the program ever sees a real frame.
"""

from __future__ import annotations

import inspect
import types
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

import numpy as np

from mission.frame import CameraIntrinsics, CameraPose, Frame, Pose
from tools.backends.projection import METHODS
from tools.registry import ToolSpec
from tools.types import Detection, Mask, Point3D, ScoredLabels, Track


def trial_frame(width: int = 64, height: int = 48) -> Frame:
    """A small synthetic frame: grey ground 20 m below a camera looking straight down."""
    rgb = np.full((height, width, 3), 110, dtype=np.uint8)
    depth = np.full((height, width), 20.0, dtype=np.float32)
    return Frame(index=0, t=0.0, rgb=rgb, depth=depth, pose=Pose(0.0, 0.0, 20.0, 0.0), camera=CameraPose.from_angles(0, 0, 20, 0, -1.5707),
                 intrinsics=CameraIntrinsics.from_fov(width, height), seg=None)


# ------------------------------------------------------------------------- plausible return values

def _uniform(labels: Sequence[str]) -> ScoredLabels:
    if not labels:
        raise ValueError("needs a non-empty list of labels")
    return ScoredLabels({v: 1.0 / len(labels) for v in labels})


def _find(frame: Frame, object_name: str) -> list[Detection]:
    return [Detection((8.0, 10.0, 24.0, 20.0), 0.9, object_name), Detection((36.0, 24.0, 52.0, 34.0), 0.6, object_name)]


def _segment(frame: Frame, detection: Detection) -> Mask:
    m = np.zeros(frame.depth.shape, dtype=bool)
    x0, y0, x1, y1 = (int(v) for v in detection.box)
    m[y0:y1, x0:x1] = True
    return Mask(m)


def _classify(frame: Frame, detection: Detection, labels: Sequence[str]) -> ScoredLabels:
    return _uniform(labels)


def _track(frame: Frame, detections: Sequence[Detection]) -> list[Track]:
    return [Track(i + 1, d.box, 3, 3, 0, d) for i, d in enumerate(detections)]


def _project_to_3d(frame: Frame, target: Mask | Detection, method: str | None) -> Point3D:
    if method is not None and method not in METHODS:
        raise ValueError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    return Point3D(np.zeros(3), np.eye(3), 10, method or METHODS[0])


#: The value each double returns once its arguments passed the tool's signature, by tool name.
PLAUSIBLE: Mapping[str, Callable[..., Any]] = types.MappingProxyType({
    "find": _find, "segment": _segment, "classify_object_attributes": _classify, "classify_object_types": _classify,
    "track": _track, "project_to_3d": _project_to_3d,
})


# ------------------------------------------------------------------------ checks from the signature

def _type_text(hint: Any) -> str:
    if hint is type(None):
        return "None"
    if isinstance(hint, type):
        return hint.__name__
    args = get_args(hint)
    if get_origin(hint) in (Union, types.UnionType):
        return " | ".join(_type_text(a) for a in args)
    origin = get_origin(hint)
    if origin is not None:
        return f"{getattr(origin, '__name__', origin)}[{', '.join(_type_text(a) for a in args)}]"
    return str(hint)


def conforms(value: Any, hint: Any) -> bool:
    """Whether `value` fits a tool parameter's type hint (a list parameter also takes a tuple; unknown hints pass)."""
    if hint is Any:
        return True
    if hint is None or hint is type(None):
        return value is None
    origin, args = get_origin(hint), get_args(hint)
    if origin in (Union, types.UnionType):
        return any(conforms(value, a) for a in args)
    if origin is Literal:
        return value in args
    if origin in (list, tuple, Sequence):
        if not isinstance(value, (list, tuple)):
            return False
        element = args[0] if len(args) == 1 or (len(args) == 2 and args[1] is Ellipsis) else Any
        return all(conforms(v, element) for v in value)
    if isinstance(hint, type):
        return isinstance(value, hint)
    return True


def _checked(spec: ToolSpec, plausible: Callable[..., Any]) -> Callable[..., Any]:
    """A double of `spec`: arguments bound to the tool's signature and checked against its hints, then `plausible`."""
    signature = spec.signature
    hints = get_type_hints(spec.func)

    def double(*args: Any, **kwargs: Any) -> Any:
        try:
            bound = signature.bind(*args, **kwargs)
        except TypeError as exc:
            raise TypeError(f"{spec.name}{_signature_text(signature)}: {exc}") from None
        bound.apply_defaults()
        for name, value in bound.arguments.items():
            hint = hints.get(name, Any)
            if not conforms(value, hint):
                raise TypeError(f"{spec.name}: '{name}' must be {_type_text(hint)}, got {type(value).__name__}")
        return plausible(*bound.args, **bound.kwargs)

    double.__name__ = double.__qualname__ = spec.name
    double.__doc__ = spec.func.__doc__
    return double


def _signature_text(signature: inspect.Signature) -> str:
    return "(" + ", ".join(signature.parameters) + ")"


def contract_doubles(tools: Mapping[str, ToolSpec]) -> dict[str, Callable[..., Any]]:
    """A checked double for each tool that has a plausible value (`PLAUSIBLE`); other tools run for real in trials."""
    return {name: _checked(spec, PLAUSIBLE[name]) for name, spec in tools.items() if name in PLAUSIBLE}
