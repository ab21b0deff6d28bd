"""The scenario file format `neusis-scenario/1`: pydantic models for mission, world and truth."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, SerializerFunctionWrapHandler, field_validator, model_serializer

from .geometry import polygon_problem
from .vocabulary import CAR_COLORS, CAR_TYPES

FORMAT = "neusis-scenario/1"

Weather = Literal["clear", "fog", "snow", "rain"]
TimeOfDay = Literal["day", "dusk", "night"]
CarType = Literal["sedan", "suv"]
CarColor = Literal["red", "orange", "yellow", "green", "blue", "white", "black", "silver"]
Identifier = Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]
Probability = Annotated[float, Field(ge=0.0, le=1.0)]
Ring = Annotated[list[tuple[float, float]], Field(min_length=3)]

assert set(CarType.__args__) == set(CAR_TYPES) and set(CarColor.__args__) == set(CAR_COLORS)  # type: ignore[attr-defined]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class _HasPolygon(_Strict):
    polygon: Ring

    @field_validator("polygon")
    @classmethod
    def _simple_polygon(cls, ring: list[tuple[float, float]]) -> list[tuple[float, float]]:
        problem = polygon_problem(ring)
        if problem:
            raise ValueError(problem)
        return ring


class Start(_Strict):
    """Where the UAV starts (ENU metres, yaw in radians CCW from +x)."""

    x: float
    y: float
    z: Annotated[float, Field(ge=0.0, le=120.0)] = 0.0
    yaw: Annotated[float, Field(ge=-10.0, le=10.0)] = 0.0


class EOI(_Strict):
    """An entity of interest, described in free text ("a red SUV")."""

    id: Identifier
    description: Annotated[str, Field(min_length=1, max_length=500)]


class AOI(_HasPolygon):
    """An area of interest with the prior probability that each EOI is inside it."""

    id: Identifier
    priors: dict[str, Probability] = Field(default_factory=dict)


class KOZ(_HasPolygon):
    """A keep-out zone the UAV must never enter (at any altitude)."""

    id: Identifier


class Mission(_Strict):
    """What the UAV is told."""

    time_limit_s: Annotated[float, Field(gt=0, le=3600)] = 300.0
    start: Start
    altitude_m: Annotated[float, Field(gt=0, le=120)] = 30.0
    eois: Annotated[list[EOI], Field(min_length=1)]
    aois: Annotated[list[AOI], Field(min_length=1)]
    kozs: list[KOZ] = Field(default_factory=list)


class Car(_Strict):
    """A car placed explicitly in the world (ground level, heading `yaw`)."""

    id: Identifier
    type: CarType
    color: CarColor
    x: float
    y: float
    yaw: float = 0.0


class WorldBackend(_Strict):
    """The environment that holds this world when it is not the built-in simulator's (e.g. an Unreal map in AirSim):
    a registered environment's name and its options (airsim: host, port, vehicle, camera)."""

    name: Identifier
    options: dict[str, str | int | float | bool] = Field(default_factory=dict)


class World(_Strict):
    """What the simulator builds (or, with `backend`, which external environment holds it)."""

    seed: Annotated[int, Field(ge=0, lt=2**32)]
    size_m: Annotated[float, Field(ge=100, le=2000)] = 500.0  # the generator needs >= 200 m
    weather: Weather = "clear"
    time_of_day: TimeOfDay = "day"
    generate: bool = True
    cars: list[Car] = Field(default_factory=list)
    backend: WorldBackend | None = None

    @model_serializer(mode="wrap")
    def _without_default_backend(self, handler: SerializerFunctionWrapHandler) -> dict[str, Any]:
        """Files of worlds without a backend are written as before the field existed."""
        data = handler(self)
        if data.get("backend") is None:
            data.pop("backend", None)
        return data


class Scenario(_Strict):
    """One scenario: the mission, the world it happens in, and the ground truth for scoring."""

    format: Literal["neusis-scenario/1"] = FORMAT
    mission: Mission
    world: World
    truth: dict[str, str] = Field(default_factory=dict)
