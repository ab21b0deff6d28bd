"""Named mission configurations: which perception, projection, tracking, world model and planner a run uses.

The presets are the rows of the paper's tables, one table for every command; a configuration is
also loadable from a TOML or JSON file (`neusis run --config my.toml`), with any field of
`RunConfig` (the world-model mode is `[worldmodel] mode`: none, reasoning, naive or bayesian).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

from mission.plugins import PluginError
from sim.environment import BUILTIN_ENVIRONMENT
from reasoner.clients import LLMSettings
from reasoner.sandbox import SandboxConfig
from tools.backends.oracle import OracleOptions
from tools.toolkit import CARNET_WEIGHTS, LIGHTMASK_WEIGHTS, ToolConfig, calibration_beside, int8_file, weights_file
from worldmodel import WorldModelConfig
from worldmodel.calibration import CALIBRATIONS

Perception = Literal["default", "weak", "oracle", "foundation"]

#: Perception backends per mode (tracking and projection are separate fields).
_PERCEPTION: dict[str, dict[str, str]] = {
    "default": {"find": "neural", "segment": "neural", "classify_object_attributes": "neural",
                "classify_object_types": "neural"},
    "weak": {"find": "classical", "segment": "classical", "classify_object_attributes": "zeroshot",
             "classify_object_types": "zeroshot"},
    "oracle": {t: "oracle" for t in ("find", "segment", "classify_object_attributes", "classify_object_types")},
    "foundation": {"find": "owlvit", "segment": "sam", "classify_object_attributes": "clip",
                   "classify_object_types": "clip"},
}


class ConfigError(ValueError):
    """A configuration name or file is unknown or invalid."""


class RunConfig(BaseModel):
    """Everything a mission run needs to know beyond the scenario (also the perception of the evaluations)."""

    model_config = ConfigDict(extra="forbid")

    name: str = "custom"
    description: str = ""
    perception: Perception = Field("default", description="default (CarNet), weak (classical + zero-shot), oracle "
                                                          "(ground truth), foundation (OWL-ViT, SAM, CLIP checkpoints)")
    projection: Literal["pointcloud", "bbox_center"] = "pointcloud"
    tracking: bool = True
    tools: ToolConfig = Field(default_factory=ToolConfig, description="backends, options and tool modules laid over "
                                                                      "the perception's choice (your own tools)")
    planner: str = Field("snac", description="a registered planner (snac.planners(); `plugins` may add more)")
    planner_options: dict[str, Any] = Field(default_factory=dict, description="passed to the planner's factory")
    environment: str = Field(BUILTIN_ENVIRONMENT, description="a registered environment (builtin: the built-in simulator; "
                                                    "airsim: AirSim / Cosys-AirSim over RPC)")
    environment_options: dict[str, Any] = Field(default_factory=dict, description="passed to the environment's "
                                                "factory (airsim: host, port, vehicle, camera, ...)")
    observers: list[str] = Field(default_factory=list, description="extra registered loop observers, by name")
    plugins: list[str] = Field(default_factory=list, description="modules with planners, environments or observers")
    camera_hz: float = Field(2.0, gt=0, le=30, description="frames per simulated second")
    speed_mps: float = Field(10.0, gt=0, le=30)
    koz_margin_m: float = Field(5.0, ge=2.0, description="KOZ inflation for planning (above the UAV's 1.5 m error)")
    swath_overlap: float = Field(0.1, ge=0, lt=1)
    oracle_radius_m: float = Field(OracleOptions.model_fields["report_radius_m"].default, gt=0,
                                   description="oracle perception reports cars within this range (m)")
    oracle_measure: Literal["ground", "depth"] = Field(OracleOptions.model_fields["measure"].default,
                                                       description="how the oracle's range is measured")
    checkpoint_dir: str | None = Field(None, description="foundation perception: folder with owlvit/, sam/, clip/")
    seed: int = Field(0, ge=0, description="planner randomness (the baseline's AOI order)")
    stop_when_all_reported: bool = Field(True, description="end the mission once every EOI has a report")
    step_ahead: bool = Field(True, description="step and render the next frame while the agent works on this one, and "
                                               "start GRiD on it while the world model updates (environments that "
                                               "can rewind); the flight and results are the same either way")
    width: int = Field(320, ge=64, le=1920)
    height: int = Field(240, ge=48, le=1080)
    sandbox: SandboxConfig = SandboxConfig()
    worldmodel: WorldModelConfig = WorldModelConfig()
    confusion: Literal["measured", "generic"] = Field(
        "measured", description="the world model's attribute classifier models: measured (the perception's "
                                "calibration file per weather and time of day, with correlated looks discounted; "
                                "worldmodel.calibration) or generic (worldmodel colour_accuracy/type_accuracy, "
                                "independent looks); perceptions without a calibration always get generic")
    llm: LLMSettings = LLMSettings()

    @model_validator(mode="after")
    def _registered(self) -> "RunConfig":
        """Planner, environment and observers must name registered plugins (those of `plugins` included)."""
        from sim import environments
        from snac import planners

        from .observers import observers

        try:
            tables = {"planner": planners(self.plugins), "environment": environments(self.plugins)}
            if self.observers:
                tables["observers"] = observers(self.plugins)
        except PluginError as exc:
            raise ValueError(f"plugins: {exc}") from None
        for field_name, names in (("planner", [self.planner]), ("environment", [self.environment]),
                                  ("observers", self.observers)):
            if not names:
                continue
            table = tables[field_name]
            for name in names:
                if name not in table.specs:
                    raise ValueError(f"{field_name}: unknown {table.kind} {name!r}; {table.kind}s: "
                                     f"{', '.join(table.names) or 'none'}")
        return self

    @model_validator(mode="after")
    def _oracle_sees_its_radius(self) -> "RunConfig":
        """With oracle perception the camera sees well (coverage map, planner footprint) only what the oracle
        reports: within `oracle_radius_m` as the oracle measures it, unless `worldmodel` sets that limit."""
        key = "seen_ground_m" if self.oracle_measure == "ground" else "seen_depth_m"
        if self.perception == "oracle" and getattr(self.worldmodel, key) is None:
            object.__setattr__(self, "worldmodel", self.worldmodel.model_copy(update={key: self.oracle_radius_m}))
        return self

    def tool_config(self) -> ToolConfig:
        """The tool backends this configuration picks."""
        b = dict(_PERCEPTION[self.perception])
        options: dict[str, dict[str, object]] = {}
        if self.perception == "oracle":
            options = {f"{t}/oracle": {"report_radius_m": self.oracle_radius_m, "measure": self.oracle_measure}
                       for t in b}
        b["track"] = "ocsort" if self.tracking else "none"
        b["project_to_3d"] = self.projection
        return ToolConfig(backends={**b, **self.tools.backends}, options={**options, **self.tools.options},
                          modules=list(self.tools.modules))

    def classifier_weights(self) -> Path | None:
        """The CarNet weights file the colour and type classifiers load (None when neither is `neural`): their
        `weights`, or its int8 form (`NAME.int8.pt`) with `int8`.

        Raises ConfigError when they load different files (one calibration file measures both)."""
        cfg = self.tool_config()
        weights = set()
        for t in ("classify_object_attributes", "classify_object_types"):
            if cfg.backends.get(t) == "neural":
                options = cfg.options.get(f"{t}/neural", {})
                path = weights_file(str(options.get("weights", CARNET_WEIGHTS)))
                weights.add(int8_file(path) if options.get("int8") else path)
        if len(weights) > 1:
            raise ConfigError(f"{self.name}: the colour and type classifiers load different CarNet weights "
                              f"({', '.join(sorted(map(str, weights)))}); one calibration file measures both")
        return weights.pop() if weights else None

    def calibration_files(self) -> dict[str, Path]:
        """The measured attribute calibration of each perception, for `worldmodel.calibration.attribute_models`:
        `CALIBRATIONS`, but classifiers on other CarNet weights than the shipped ones use the file beside those
        (`NAME.confusion.json`)."""
        files = dict(CALIBRATIONS)
        weights = self.classifier_weights()
        if weights is not None and weights != weights_file(CARNET_WEIGHTS):
            files[self.perception] = calibration_beside(weights)
        return files


def _preset(name: str, description: str, mode: str | None = None, **fields: object) -> RunConfig:
    if mode is not None:
        fields["worldmodel"] = WorldModelConfig(mode=mode)  # type: ignore[arg-type]
    return RunConfig(name=name, description=description, **fields)


def _neural_options(**options: object) -> ToolConfig:
    """The same options for every `neural` backend of the default perception (they must agree on the network)."""
    return ToolConfig(options={f"{t}/neural": dict(options) for t, b in _PERCEPTION["default"].items()
                               if b == "neural"})


#: The one table of named configurations: `neusis run`, `neusis bench`, `neusis perception eval`,
#: `neusis worldmodel eval` and the benchmarks all take their names from here.
PRESETS: dict[str, RunConfig] = {c.name: c for c in (
    _preset("neusis", "the full system: CarNet perception, point-cloud projection, OC-SORT, Bayesian world "
            "model, SNaC planner"),
    _preset("baseline", "the paper's first row: lawnmower planner, weak perception, bbox-centre projection, no "
            "tracking, no world model", "none", perception="weak", projection="bbox_center", tracking=False,
            planner="lawnmower"),
    _preset("neusis-int8", "the full system with CarNet quantised to int8 (tools/weights/carnet.int8.pt, with its "
            "own colour/type calibration beside it): the float network's accuracy, faster on the CPU",
            tools=_neural_options(int8=True)),
    _preset("neusis-lightmask", "the full system with CarNet's light mask head (tools/weights/carnet.lightmask.pt: "
            "the shipped encoder, features and probes with a small mask head, `neusis train perception --mask-head "
            "light --backbone`; its own colour/type calibration beside it): half the multiply-adds",
            tools=_neural_options(weights=LIGHTMASK_WEIGHTS)),
    _preset("default-nowm", "CarNet perception, point cloud, tracking, no world model", "none"),
    _preset("default-nowm-notrack", "CarNet perception, point cloud, no tracking, no world model, SNaC: Table I's "
            "fifth row and Table II's fourth", "none", tracking=False),
    _preset("default-nowm-lawnmower", "CarNet perception, point cloud, no tracking, no world model, lawnmower: "
            "Table I's third row", "none", tracking=False, planner="lawnmower"),
    _preset("baseline-snac", "the baseline's weak perception, bbox-centre projection, no tracking, no world model, "
            "with SNaC: Table I's second row and Table II's first", "none", perception="weak",
            projection="bbox_center", tracking=False),
    _preset("weak-nowm", "weak perception (classical detector, zero-shot classifiers), point cloud, no tracking, no "
            "world model, SNaC: Table II's second row", "none", perception="weak", tracking=False),
    _preset("neural-zeroshot-nowm", "CarNet's detector and masks with the zero-shot colour and type classifiers, "
            "point cloud, no tracking, no world model, SNaC: Table II's third row", "none", tracking=False,
            tools=ToolConfig(backends={"classify_object_attributes": "zeroshot", "classify_object_types": "zeroshot"})),
    _preset("default-bbox", "CarNet perception with bbox-centre projection, Bayesian world model",
            projection="bbox_center"),
    _preset("default-notrack", "CarNet perception without tracking, Bayesian world model", tracking=False),
    _preset("weak-wm", "weak perception, point cloud, tracking, Bayesian world model", perception="weak"),
    _preset("reasoning-only", "CarNet perception, world reasoning only (no accumulation)", "reasoning"),
    _preset("naive", "CarNet perception, naive accumulation", "naive"),
    _preset("oracle", "ground-truth perception (cars within 25 m on the ground), Bayesian world model, SNaC: "
            "Table IV's last row", perception="oracle"),
    *(_preset(f"{base}-{row}", f"{what} with the {planner} planner: Table IV's {label} row", perception=perception,
              planner=planner)
      for base, perception, what in (("oracle", "oracle", "ground-truth perception"),
                                     ("neusis", "default", "the full system"))
      for row, planner, label in (("lawnmower", "lawnmower", "baseline"),
                                  ("selection", "belief-greedy", "'+ AOI selection'"),
                                  ("optimised", "optimised-lawnmower", "'+ optimisation'"))),
    _preset("oracle-depth", "ground-truth perception within 25 m of planar depth (a strip under the UAV), SNaC",
            perception="oracle", oracle_measure="depth"),
    _preset("oracle-depth-lawnmower", "ground-truth perception within 25 m of planar depth, lawnmower",
            perception="oracle", oracle_measure="depth", planner="lawnmower"),
    _preset("foundation", "foundation models from checkpoint_dir (OWL-ViT find, SAM masks, zero-shot CLIP colour "
            "and type), point cloud, OC-SORT, Bayesian world model", perception="foundation"),
)}


def load_config(spec: str) -> RunConfig:
    """A preset by name, or a TOML/JSON file of RunConfig fields (a file may start from `preset = "name"`)."""
    if spec in PRESETS:
        return PRESETS[spec]
    path = Path(spec)
    if not path.suffix and not path.exists():
        raise ConfigError(f"unknown configuration {spec!r}; presets: {', '.join(PRESETS)} (or a .toml/.json file)")
    try:
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such configuration file") from None
    except (OSError, ValueError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read ({exc})") from exc
    base = data.pop("preset", None)
    try:
        if base is not None:
            if base not in PRESETS:
                raise ConfigError(f"{path}: preset {base!r} unknown; presets: {', '.join(PRESETS)}")
            merged = PRESETS[base].model_dump()
            merged["name"] = data.get("name", path.stem)
            for k, v in data.items():
                merged[k] = {**merged[k], **v} if isinstance(v, dict) and isinstance(merged.get(k), dict) else v
            data = merged
        data.setdefault("name", path.stem)
        return RunConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{path}: {validation_message(exc)}") from None


def validation_message(exc: ValidationError) -> str:
    """The first error of a validation as `field.path: what is wrong`."""
    first = exc.errors()[0]
    where = ".".join(str(p) for p in first["loc"])
    msg = str(first["msg"]).removeprefix("Value error, ")
    return f"{where}: {msg}" if where else msg
