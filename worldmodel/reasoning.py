"""World reasoning: domain rules that refine or discard an observation, each small, named and traced.

A rule takes the observation's point and the world knowledge and returns a `RuleResult`: keep,
refine (a better point) or discard, with a reason. `apply_rules` runs them in order and returns the
final point (or None) and the trace.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from tools.localisation import robust_centre
from tools.types import Point3D

from .knowledge import WorldKnowledge

#: Heights (m above ground) where a car's visible surface can be.
CAR_MIN_Z, CAR_MAX_Z = 0.15, 2.3
#: A car's centre estimate above this is "high above the ground".
CAR_CENTRE_MAX_Z = 3.0
CAR_CENTRE_MIN_Z = -1.0


@dataclass(frozen=True)
class RuleResult:
    """What one rule did to an observation."""

    rule: str
    action: Literal["keep", "refine", "discard"]
    reason: str = ""
    point: Point3D | None = None


Rule = Callable[[Point3D, WorldKnowledge], RuleResult]


def drop_infeasible_points(point: Point3D, world: WorldKnowledge) -> RuleResult:
    """Remove masked depth points that cannot be on a car (ground, too high, inside static voxels or on
    building/hedge/fence cells) and re-centre on the rest (needs the point's `samples`, >= 8 left)."""
    name = "drop_infeasible_points"
    if point.samples is None or len(point.samples) == 0:
        return RuleResult(name, "keep", "no depth samples to refine")
    s = point.samples.astype(np.float64)
    z = s[:, 2] - world.ground_z
    ok = (z >= CAR_MIN_Z) & (z <= CAR_MAX_Z)
    ok &= ~world.maps.occupancy.is_occupied(s)
    ok &= ~world.solid(s[:, :2])
    n_bad = int((~ok).sum())
    if n_bad == 0:
        return RuleResult(name, "keep", "all depth samples feasible")
    if ok.sum() < 8:
        return RuleResult(name, "keep", f"{n_bad} of {len(s)} samples infeasible; too few left to re-centre")
    centre = robust_centre(s[ok])
    refined = replace(point, xyz=centre, samples=s[ok].astype(np.float32), extras={**point.extras, "dropped": n_bad})
    return RuleResult(name, "refine", f"dropped {n_bad} of {len(s)} samples (ground, walls, too high)", refined)


def car_on_the_ground(point: Point3D, world: WorldKnowledge) -> RuleResult:
    """Discard a car whose centre is high above the ground (or below it)."""
    z = point.z - world.ground_z
    if z > CAR_CENTRE_MAX_Z:
        return RuleResult("car_on_the_ground", "discard", f"centre {z:.1f} m above the ground")
    if z < CAR_CENTRE_MIN_Z:
        return RuleResult("car_on_the_ground", "discard", f"centre {-z:.1f} m below the ground")
    return RuleResult("car_on_the_ground", "keep")


def not_inside_a_structure(point: Point3D, world: WorldKnowledge) -> RuleResult:
    """Discard a car whose centre is on a building footprint (a roof), a hedge or a fence."""
    if bool(world.solid(point.xyz[None, :2])[0]):
        return RuleResult("not_inside_a_structure", "discard", "centre on a building, hedge or fence cell")
    return RuleResult("not_inside_a_structure", "keep")


def not_inside_static_voxels(point: Point3D, world: WorldKnowledge) -> RuleResult:
    """Discard a car whose centre (at car height) falls inside an occupied voxel of the static world."""
    probe = np.array([[point.x, point.y, world.ground_z + 0.8]])
    if bool(world.maps.occupancy.is_occupied(probe)[0]):
        return RuleResult("not_inside_static_voxels", "discard", "centre inside an occupied voxel at car height")
    return RuleResult("not_inside_static_voxels", "keep")


def inside_the_world(point: Point3D, world: WorldKnowledge) -> RuleResult:
    """Discard a point outside the mission's world."""
    if not bool(world.inside_world(point.xyz[None, :2])[0]):
        return RuleResult("inside_the_world", "discard", "outside the world's extent")
    return RuleResult("inside_the_world", "keep")


DEFAULT_RULES: tuple[Rule, ...] = (drop_infeasible_points, inside_the_world, car_on_the_ground,
                                   not_inside_a_structure, not_inside_static_voxels)


def apply_rules(point: Point3D, world: WorldKnowledge, rules: Sequence[Rule] = DEFAULT_RULES
                ) -> tuple[Point3D | None, tuple[RuleResult, ...]]:
    """Run the rules in order: the refined point (None when a rule discarded it) and what each rule did."""
    trace = []
    for rule in rules:
        r = rule(point, world)
        trace.append(r)
        if r.action == "discard":
            return None, tuple(trace)
        if r.action == "refine" and r.point is not None:
            point = r.point
    return point, tuple(trace)
