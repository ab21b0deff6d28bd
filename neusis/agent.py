"""The agent assembled from a configuration: factories for the tools, GRiD, the world model and the planner.

Every frame loop of the toolkit (missions, the evaluations, the benchmarks) builds its parts with
these factories, so a configuration means the same thing everywhere. The environment is only read
through its protocols: `prior_maps()` and `camera` for every environment, `GroundTruth` for the
oracle tools.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from grid import Grid
from mission.descriptions import Description, parse_description
from mission.schema import Scenario
from reasoner import ProgramCache, Reasoner, Sandbox, WorkerLaunch
from reasoner.clients import make_client
from sim import BUILTIN_ENVIRONMENT, Environment, EnvironmentSettings, GroundTruth, environments
from snac import Footprint, Navigator, Planner, PlannerContext, planners, swath_width
from tools import Registry, ToolResources
from tools.toolkit import ObjectInfo
from worldmodel import WorldKnowledge, WorldModel
from worldmodel.calibration import attribute_models

from .run_config import ConfigError, RunConfig


@dataclass
class Agent:
    """GRiD, the world model and the planner of one mission (with the navigator they plan around)."""

    grid: Grid
    world_model: WorldModel
    planner: Planner
    navigator: Navigator
    descriptions: Mapping[str, Description]
    setup_s: dict[str, float] = field(default_factory=dict)
    """Wall time spent building parts, by timing component (e.g. "planning": the navigator's graph)."""
    footprint: Footprint | None = None
    """The ground the camera sees well (the coverage map's limits): planning and the oracle bound."""

    def close(self) -> None:
        """Stop the sandbox worker."""
        self.grid.close()


def make_environment(config: RunConfig, scenario: Scenario | None = None) -> Environment:
    """The environment the mission flies in, with ground truth (segmentation) when the perception is the oracle.

    It is the configuration's (`environment`, `environment_options`), unless the scenario's world names its own
    (`world.backend`, e.g. an Unreal map in AirSim): then that one, with the scenario's options and the
    configuration's `environment_options` over them (a machine's host, say). A configuration that names another
    environment than the scenario's is refused."""
    name, options = config.environment, dict(config.environment_options)
    backend = scenario.world.backend if scenario is not None else None
    if backend is not None:
        if config.environment not in (BUILTIN_ENVIRONMENT, backend.name):
            raise ConfigError(f"{config.name}: environment {config.environment!r}, but the scenario's world is in "
                              f"{backend.name!r} (world.backend)")
        name, options = backend.name, {**backend.options, **options}
    settings = EnvironmentSettings(width=config.width, height=config.height,
                                   ground_truth=config.perception == "oracle", options=options)
    return environments(config.plugins).create(name, settings)


def truth_resources(env: Environment) -> ToolResources:
    """Segmentation id -> ObjectInfo (true type and colour of cars), for the oracle tools."""
    if not isinstance(env, GroundTruth):
        raise ConfigError(f"perception 'oracle' needs an environment with ground truth; "
                          f"{type(env).__name__} has none (it does not implement sim.GroundTruth)")
    return ToolResources(objects={
        o.seg_id: ObjectInfo(o.name, o.kind, o.car.type if o.car else None, o.car.color if o.car else None)
        for o in env.truth_objects()})


def tool_resources(config: RunConfig, env: Environment) -> ToolResources:
    """What the configuration's backends need: ground truth for the oracle, the checkpoint folder for foundation."""
    res = truth_resources(env) if config.perception == "oracle" else ToolResources()
    if config.checkpoint_dir is not None:
        res = dataclasses.replace(res, checkpoint_dir=Path(config.checkpoint_dir))
    return res


def parse_descriptions(scenario: Scenario) -> dict[str, Description]:
    """Each EOI's description parsed once, for the reasoner, GRiD and the world model."""
    return {e.id: parse_description(e.description) for e in scenario.mission.eois}


def make_grid(config: RunConfig, descriptions: Mapping[str, Description], resources: ToolResources,
              cache_dir: str | None = None, launch: WorkerLaunch | None = None) -> Grid:
    """A sandbox with the configuration's tools and a program per EOI from the reasoner (LLM or synthesizer);
    `launch`: its worker, started ahead."""
    sandbox = Sandbox(config.tool_config(), resources, config.sandbox, launch)
    try:
        registry = Registry.discover()
        client = make_client(config.llm, sorted(registry.tools))
        reasoner = Reasoner(registry, client, ProgramCache(cache_dir),
                            checker=lambda p, q: sandbox.trial(p, q).error)
        return Grid.for_descriptions(list(descriptions.items()), reasoner, sandbox)
    except BaseException:
        sandbox.close()
        raise


def make_world_model(config: RunConfig, scenario: Scenario, env: Environment,
                     descriptions: Mapping[str, Description]) -> WorldModel:
    """The configuration's world model over the environment's prior maps, with the attribute models of its
    perception under the scenario's weather and time of day (`worldmodel.calibration.attribute_models`: the
    UAV knows the time and senses fog, rain and snow)."""
    wm = config.worldmodel
    colour, car_type = attribute_models(config.perception, scenario.world.weather, scenario.world.time_of_day,
                                        config.confusion, config.tool_config().backends, wm.colour_accuracy,
                                        wm.type_accuracy, config.calibration_files())
    return WorldModel(scenario.mission, WorldKnowledge.from_scenario(scenario, env.prior_maps()), wm,
                      colour_model=colour, type_model=car_type, descriptions=descriptions)


def make_navigator(config: RunConfig, scenario: Scenario) -> Navigator:
    """A visibility-graph navigator around the mission's KOZs, inflated by the configured margin."""
    return Navigator.for_mission(scenario.mission, margin_m=config.koz_margin_m)


def make_footprint(config: RunConfig, scenario: Scenario, env: Environment) -> Footprint:
    """The environment's camera at the mission altitude, limited to what the world model counts as seen."""
    cam, k, wm = env.camera, env.camera.intrinsics, config.worldmodel
    return Footprint.of_camera(scenario.mission.altitude_m, k.width, k.height, k.fx, k.fy, cam.pitch_deg,
                               wm.seen_range_m, wm.seen_ground_m, wm.seen_depth_m)


def make_planner(config: RunConfig, scenario: Scenario, env: Environment, navigator: Navigator,
                 extra_modules: Sequence[str] = ()) -> Planner:
    """The registered planner `config.planner`, built for this mission and the environment's camera."""
    cam = env.camera
    swath = swath_width(scenario.mission.altitude_m, cam.hfov_deg, cam.pitch_deg, config.swath_overlap)
    context = PlannerContext(scenario.mission, navigator, swath, config.seed, dict(config.planner_options),
                             make_footprint(config, scenario, env))
    return planners([*config.plugins, *extra_modules]).create(config.planner, context)


def assemble_agent(config: RunConfig, scenario: Scenario, env: Environment, cache_dir: str | None = None,
                   extra_modules: Sequence[str] = (), launch: WorkerLaunch | None = None) -> Agent:
    """The whole agent for one mission in an environment that was just reset to the scenario; `launch`: the
    sandbox's worker, started ahead (`reasoner.WorkerLaunch`). The grid comes last: the world model and the
    planner are built while that worker still starts, instead of after it."""
    descriptions = parse_descriptions(scenario)
    wm = make_world_model(config, scenario, env, descriptions)
    t0 = time.perf_counter()
    navigator = make_navigator(config, scenario)
    planner = make_planner(config, scenario, env, navigator, extra_modules)
    planning_s = time.perf_counter() - t0
    footprint = make_footprint(config, scenario, env)
    grid = make_grid(config, descriptions, tool_resources(config, env), cache_dir, launch)
    return Agent(grid, wm, planner, navigator, descriptions, {"planning": planning_s}, footprint)
