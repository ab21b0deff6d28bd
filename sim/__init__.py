"""Environments: the built-in ray-cast simulator (and, later, the AirSim adapter)."""

from .environment import Collision, Command, Environment, FlyPath, Hover, KOZEvent, StepResult
from .lighting import Conditions, conditions_for
from .render import Renderer, RenderOutput
from .scene import SceneMesh, SceneObject, build_scene
from .simulator import BuiltinSimulator, SimConfig, street_lamps
from .uav import PointMassUAV, UAVLimits, UAVState

__all__ = [
    "BuiltinSimulator", "Collision", "Command", "Conditions", "Environment", "FlyPath", "Hover", "KOZEvent",
    "PointMassUAV", "RenderOutput", "Renderer", "SceneMesh", "SceneObject", "SimConfig", "StepResult",
    "UAVLimits", "UAVState", "build_scene", "conditions_for", "street_lamps",
]
