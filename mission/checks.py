"""Checks across fields of a scenario that pydantic's per-field validation cannot make."""

from __future__ import annotations

from collections.abc import Iterable, Iterator

from shapely.geometry import Point

from .descriptions import DescriptionError, parse_description
from .errors import ScenarioError
from .geometry import polygon_from_points, world_bounds
from .layout import Layout
from .schema import Scenario
from .world import ResolvedWorld, car_spec, layout_for, resolve_world


def _duplicates(kind: str, ids: Iterable[str]) -> Iterator[ScenarioError]:
    seen: set[str] = set()
    for i, ident in enumerate(ids):
        if ident in seen:
            yield ScenarioError(f"{kind}[{i}].id", f"duplicate id '{ident}'")
        seen.add(ident)


def scenario_problems(scenario: Scenario, layout: Layout | None = None) -> list[ScenarioError]:
    """Every cross-field problem of a scenario, in file order; empty when it is valid."""
    m, w = scenario.mission, scenario.world
    out: list[ScenarioError] = []
    out += _duplicates("mission.eois", (e.id for e in m.eois))
    out += _duplicates("mission.aois", (a.id for a in m.aois))
    out += _duplicates("mission.kozs", (k.id for k in m.kozs))
    out += _duplicates("world.cars", (c.id for c in w.cars))
    for i, e in enumerate(m.eois):
        try:
            parse_description(e.description)
        except DescriptionError as exc:  # an unknown word, no attribute, or a formula no car (or every car) matches
            out.append(ScenarioError(f"mission.eois[{i}].description", str(exc)))
    bounds = world_bounds(w.size_m)
    half = w.size_m / 2
    if not bounds.covers(Point(m.start.x, m.start.y)):
        out.append(ScenarioError("mission.start", f"({m.start.x}, {m.start.y}) is outside the world "
                                                  f"[-{half:g}, {half:g}] m"))
    eoi_ids = {e.id for e in m.eois}
    for i, a in enumerate(m.aois):
        if not bounds.covers(polygon_from_points(a.polygon)):
            out.append(ScenarioError(f"mission.aois[{i}].polygon",
                                     f"AOI '{a.id}' extends outside the world [-{half:g}, {half:g}] m"))
        for eoi in a.priors:
            if eoi not in eoi_ids:
                out.append(ScenarioError(f"mission.aois[{i}].priors.{eoi}", f"unknown EOI '{eoi}' "
                                         f"(EOIs: {', '.join(sorted(eoi_ids))})"))
    layout = layout or layout_for(scenario)
    start_spot = Point(m.start.x, m.start.y).buffer(1.0)
    blocker = layout.solid_at(start_spot)
    if blocker is not None and (house := layout.house_at(start_spot)) is not None and m.start.z <= house.height:
        out.append(ScenarioError("mission.start", f"({m.start.x}, {m.start.y}, {m.start.z}) is inside building "
                                                  f"'{house.id}'"))
    elif blocker is not None and m.start.z < 3.0:
        out.append(ScenarioError("mission.start", f"({m.start.x}, {m.start.y}) is on '{blocker}' "
                                                  "(a fence, hedge or tree trunk)"))
    for i, k in enumerate(m.kozs):
        if polygon_from_points(k.polygon).covers(Point(m.start.x, m.start.y)):
            out.append(ScenarioError("mission.start", f"({m.start.x}, {m.start.y}) is inside KOZ '{k.id}'"))
    generated_ids = {c.id for c in layout.cars}
    footprints = [car_spec(c).footprint() for c in w.cars]
    for i, c in enumerate(w.cars):
        fp = footprints[i]
        if c.id in generated_ids:
            out.append(ScenarioError(f"world.cars[{i}].id", f"duplicate id '{c.id}': a generated car has it "
                                     "(generated cars are named c001, c002, ...)"))
        if not bounds.contains(fp):
            out.append(ScenarioError(f"world.cars[{i}]", f"car '{c.id}' at ({c.x}, {c.y}) is off the ground: "
                                     f"outside the world [-{half:g}, {half:g}] m"))
            continue
        house = layout.house_at(fp)
        if house is not None:
            out.append(ScenarioError(f"world.cars[{i}]", f"car '{c.id}' at ({c.x}, {c.y}) is inside building "
                                     f"'{house.id}'"))
    for j, c in enumerate(w.cars):
        for i in range(j):
            if footprints[j].intersects(footprints[i]):
                out.append(ScenarioError(f"world.cars[{j}]", f"car '{c.id}' overlaps car '{w.cars[i].id}'"))
                break
    world: ResolvedWorld = resolve_world(scenario, layout)
    car_ids = {c.id for c in world.cars}
    for eoi, car in scenario.truth.items():
        if eoi not in eoi_ids:
            out.append(ScenarioError(f"truth.{eoi}", f"unknown EOI '{eoi}'"))
        elif car not in car_ids:
            out.append(ScenarioError(f"truth.{eoi}", f"car '{car}' does not exist in the world"))
    return out


def check_scenario(scenario: Scenario, layout: Layout | None = None) -> None:
    """Raise the first cross-field problem of a scenario as a ScenarioError."""
    problems = scenario_problems(scenario, layout)
    if problems:
        first = problems[0]
        raise ScenarioError(first.field, first.message, more=len(problems) - 1)
