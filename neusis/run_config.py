"""Named mission configurations: which perception, projection, tracking, world model and planner a run uses.

The presets are the rows of the paper's tables; a configuration is also loadable from a TOML or
JSON file (`neusis run --config my.toml`), with any field of `RunConfig`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib

from reasoner.clients import LLMSettings
from reasoner.sandbox import SandboxConfig
from tools.toolkit import ToolConfig
from worldmodel import WorldModelConfig

Perception = Literal["default", "weak", "oracle"]
WorldModelMode = Literal["off", "reasoning", "naive", "bayesian"]


class ConfigError(ValueError):
    """A configuration name or file is unknown or invalid."""


class RunConfig(BaseModel):
    """Everything a mission run needs to know beyond the scenario."""

    model_config = ConfigDict(extra="forbid")

    name: str = "custom"
    description: str = ""
    perception: Perception = Field("default", description="default (CarNet), weak (classical + zero-shot), oracle")
    projection: Literal["pointcloud", "bbox_center"] = "pointcloud"
    tracking: bool = True
    world_model: WorldModelMode = "bayesian"
    planner: Literal["lawnmower"] = Field("lawnmower", description="the baseline lawnmower (SNaC arrives later)")
    camera_hz: float = Field(2.0, gt=0, le=30, description="frames per simulated second")
    speed_mps: float = Field(10.0, gt=0, le=30)
    koz_margin_m: float = Field(5.0, ge=2.0, description="KOZ inflation for planning (above the UAV's 1.5 m error)")
    swath_overlap: float = Field(0.1, ge=0, lt=1)
    oracle_radius_m: float = Field(25.0, gt=0, description="oracle perception reports cars within this range")
    seed: int = Field(0, ge=0, description="planner randomness (the baseline's AOI order)")
    stop_when_all_reported: bool = Field(True, description="end the mission once every EOI has a report")
    width: int = Field(320, ge=64, le=1920)
    height: int = Field(240, ge=48, le=1080)
    sandbox: SandboxConfig = SandboxConfig()
    worldmodel: WorldModelConfig = WorldModelConfig()
    llm: LLMSettings = LLMSettings()

    def tool_config(self) -> ToolConfig:
        """The tool backends this configuration picks."""
        if self.perception == "default":
            b = {"find": "neural", "segment": "neural", "classify_object_attributes": "neural",
                 "classify_object_types": "neural"}
            options: dict[str, dict[str, object]] = {}
        elif self.perception == "weak":
            b = {"find": "classical", "segment": "classical", "classify_object_attributes": "zeroshot",
                 "classify_object_types": "zeroshot"}
            options = {}
        else:
            b = {t: "oracle" for t in ("find", "segment", "classify_object_attributes", "classify_object_types")}
            options = {f"{t}/oracle": {"report_radius_m": self.oracle_radius_m} for t in b}
        b["track"] = "ocsort" if self.tracking else "none"
        b["project_to_3d"] = self.projection
        return ToolConfig(backends=b, options=options)

    def worldmodel_config(self) -> WorldModelConfig:
        mode = "none" if self.world_model == "off" else self.world_model
        update: dict[str, object] = {"mode": mode}
        if mode in ("none", "reasoning"):
            update["min_observations"] = 1
        return self.worldmodel.model_copy(update=update)


def _preset(name: str, description: str, **fields: object) -> RunConfig:
    return RunConfig(name=name, description=description, **fields)


PRESETS: dict[str, RunConfig] = {c.name: c for c in (
    _preset("neusis", "the full system: CarNet perception, point-cloud projection, OC-SORT, Bayesian world "
            "model (planner: the lawnmower until SNaC lands)"),
    _preset("baseline", "the paper's first row: lawnmower planner, weak perception, bbox-centre projection, no "
            "tracking, no world model", perception="weak", projection="bbox_center", tracking=False, world_model="off"),
    _preset("default-nowm", "CarNet perception, point cloud, tracking, no world model", world_model="off"),
    _preset("default-bbox", "CarNet perception with bbox-centre projection, Bayesian world model",
            projection="bbox_center"),
    _preset("default-notrack", "CarNet perception without tracking, Bayesian world model", tracking=False),
    _preset("weak-wm", "weak perception, point cloud, tracking, Bayesian world model", perception="weak"),
    _preset("reasoning-only", "CarNet perception, world reasoning only (no accumulation)", world_model="reasoning"),
    _preset("naive", "CarNet perception, naive accumulation", world_model="naive"),
    _preset("oracle", "ground-truth perception (cars within 25 m), Bayesian world model: for planner studies",
            perception="oracle"),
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
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ConfigError(f"{path}: {where}: {first['msg']}") from None
