"""The resolved world of a scenario: its layout plus explicit cars, generated cars they displace removed."""

from __future__ import annotations

from dataclasses import dataclass

from shapely.strtree import STRtree

from .layout import CarSpec, Layout, empty_layout, generate_layout
from .schema import Car, Scenario


@dataclass(frozen=True)
class ResolvedWorld:
    """What the simulator builds for a scenario: the static layout and every car in it."""

    layout: Layout
    cars: tuple[CarSpec, ...]

    def car(self, car_id: str) -> CarSpec:
        for c in self.cars:
            if c.id == car_id:
                return c
        raise KeyError(car_id)


def car_spec(car: Car) -> CarSpec:
    """The simulator's view of an explicit scenario car."""
    return CarSpec(car.id, car.type, car.color, car.x, car.y, car.yaw)


def layout_for(scenario: Scenario) -> Layout:
    """The static layout of the scenario's world (procedural or bare ground)."""
    w = scenario.world
    return generate_layout(w.seed, w.size_m) if w.generate else empty_layout(w.seed, w.size_m)


def resolve_world(scenario: Scenario, layout: Layout | None = None) -> ResolvedWorld:
    """Combine generated and explicit cars; a generated car that an explicit one overlaps is removed."""
    layout = layout or layout_for(scenario)
    explicit = [car_spec(c) for c in scenario.world.cars]
    if explicit and layout.cars:
        index = STRtree([c.footprint().buffer(0.3) for c in explicit])
        kept = [g for g in layout.cars if not len(index.query(g.footprint(), predicate="intersects"))]
    else:
        kept = list(layout.cars)
    return ResolvedWorld(layout=layout, cars=tuple(kept) + tuple(explicit))
