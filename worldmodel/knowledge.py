"""What the world model knows before the first frame: maps of the static world and the mission's areas."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry import Point, Polygon
from shapely.prepared import prep

from mission.maps import BEV_CLASSES, PriorMaps
from mission.schema import Scenario

#: BEV classes a car cannot stand on.
SOLID_CLASSES = ("building", "hedge", "fence")


@dataclass(frozen=True, eq=False)
class AOIArea:
    """An AOI's polygon (shapely) and the prior P(EOI in it) for each EOI."""

    id: str
    polygon: Polygon
    priors: dict[str, float]

    def contains(self, x: float, y: float) -> bool:
        return bool(self.polygon.covers(Point(x, y)))


@dataclass(frozen=True, eq=False)
class WorldKnowledge:
    """Prior maps (BEV classes, voxel occupancy), the world's extent and the AOIs."""

    maps: PriorMaps
    half_size_m: float
    aois: tuple[AOIArea, ...]
    ground_z: float = 0.0

    @classmethod
    def from_scenario(cls, scenario: Scenario, maps: PriorMaps) -> "WorldKnowledge":
        aois = tuple(AOIArea(a.id, Polygon(a.polygon), dict(a.priors)) for a in scenario.mission.aois)
        return cls(maps, scenario.world.size_m / 2, aois)

    def bev_class(self, xy: np.ndarray) -> np.ndarray:
        """BEV class names' codes at ENU points (N x 2)."""
        p = np.atleast_2d(xy)
        return self.maps.bev.class_at(p[:, 0], p[:, 1])

    def solid(self, xy: np.ndarray) -> np.ndarray:
        """Whether each point's BEV cell is a building, hedge or fence."""
        codes = [BEV_CLASSES.index(c) for c in SOLID_CLASSES]
        return np.isin(self.bev_class(xy), codes)

    def inside_world(self, xy: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(xy)
        return (np.abs(p[:, 0]) <= self.half_size_m) & (np.abs(p[:, 1]) <= self.half_size_m)

    def aois_for(self, eoi_id: str) -> tuple[AOIArea, ...]:
        """The AOIs where the EOI may be (prior > 0)."""
        return tuple(a for a in self.aois if a.priors.get(eoi_id, 0.0) > 0)


def prepared(polygon: Polygon):  # noqa: ANN201 - shapely's prepared geometry type
    """A prepared polygon for many containment tests."""
    return prep(polygon)
