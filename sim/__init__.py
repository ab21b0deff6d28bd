"""Environments: the protocol, its optional capabilities, and the built-in ray-cast simulator."""

from .environment import (CameraSpec, CameraViews, Collision, Command, Environment, EnvironmentSettings, FlyPath,
                          GroundTruth, Hover, KOZEvent, Rewindable, StepResult, TruthObject, BUILTIN_ENVIRONMENT, ENVIRONMENT_MODULES,
                          environment, environments)
from .lighting import Conditions, conditions_for
from .navigation import NavigationErrorConfig, NavigationTrack
from .render import Renderer, RenderOutput
from .scene import SceneMesh, SceneObject, build_scene
from .simulator import BuiltinSimulator, SimConfig, builtin_environment, street_lamps
from .uav import PointMassUAV, UAVLimits, UAVState

__all__ = [
    "BUILTIN_ENVIRONMENT", "ENVIRONMENT_MODULES", "BuiltinSimulator", "CameraSpec", "CameraViews", "Collision", "Command", "Conditions", "Environment",
    "EnvironmentSettings", "FlyPath", "GroundTruth", "Hover", "KOZEvent", "NavigationErrorConfig", "NavigationTrack", "PointMassUAV", "RenderOutput", "Renderer", "Rewindable",
    "SceneMesh", "SceneObject", "SimConfig", "StepResult", "TruthObject", "UAVLimits", "UAVState", "build_scene", "builtin_environment", "conditions_for", "environment", "environments", "street_lamps",
]
