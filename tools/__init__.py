"""The typed tool API (find, segment, classify_*, track, project_to_3d, crop) and its backends.

`Toolkit(ToolConfig(...), ToolResources(...))` binds one backend per tool; `Registry.discover()`
lists every tool and backend and renders the API description the reasoner's prompt shows.
"""

from .registry import BackendSpec, Registry, RegistryError, ToolSpec, backend, tool
from .toolkit import ObjectInfo, ToolConfig, Toolkit, ToolResources
from .types import Box, Detection, Mask, Point3D, ScoredLabels, Track, box_iou

__all__ = [
    "BackendSpec", "Box", "Detection", "Mask", "ObjectInfo", "Point3D", "Registry", "RegistryError", "ScoredLabels",
    "ToolConfig", "ToolResources", "ToolSpec", "Toolkit", "Track", "backend", "box_iou", "tool",
]
