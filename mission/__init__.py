"""The data model every part shares: scenario schema, layout, geometry, frames, maps and scoring."""

from .checks import check_scenario, scenario_problems
from .errors import ScenarioError
from .frame import CameraIntrinsics, CameraPose, Frame, Pose
from .generator import (EVALUATION_SEEDS, RESERVED_SEEDS_FROM, TRAINING_SEEDS, GenerationError,
                        GeneratorRequest, generate_scenario)
from .io import atomic_write_text, load_scenario, parse_scenario, save_scenario, scenario_json
from .layout import CAR_DIMENSIONS, CarSpec, Layout, generate_layout
from .maps import BEV_CLASSES, BEVMap, GridSpec, OccupancyGrid, PriorMaps
from .schema import AOI, EOI, FORMAT, KOZ, Car, Mission, Scenario, Start, World
from .scoring import MATCH_RADIUS_M, EOIReport, Score, score_reports
from .vocabulary import CAR_COLORS, CAR_TYPES, named_attributes
from .world import ResolvedWorld, layout_for, resolve_world

__all__ = [
    "AOI", "BEV_CLASSES", "BEVMap", "CAR_COLORS", "CAR_DIMENSIONS", "CAR_TYPES", "CameraIntrinsics", "CameraPose",
    "Car", "CarSpec", "EOI", "EOIReport", "EVALUATION_SEEDS", "FORMAT", "Frame", "GenerationError",
    "GeneratorRequest", "GridSpec", "KOZ", "Layout", "MATCH_RADIUS_M", "Mission", "OccupancyGrid", "Pose",
    "PriorMaps", "RESERVED_SEEDS_FROM", "ResolvedWorld", "Scenario", "ScenarioError", "Score", "Start",
    "TRAINING_SEEDS", "World", "atomic_write_text", "check_scenario", "generate_layout", "generate_scenario",
    "layout_for", "load_scenario", "named_attributes", "parse_scenario", "resolve_world", "save_scenario",
    "scenario_json", "scenario_problems", "score_reports",
]
