"""The planners of the paper's Table IV, each a composition of the stages, registered by name:

| planner | Selection | Coverage | replans when |
|---|---|---|---|
| `lawnmower` (baseline, `snac.lawnmower`) | random order, every AOI whole | boustrophedon | the plan is flown |
| `belief-greedy` (+ AOI selection) | expected EOIs per second, every AOI whole | boustrophedon, a revisit over the gaps | each AOI is swept |
| `optimised-lawnmower` (+ optimisation) | the constraint model, with time budgets | boustrophedon, a revisit over the gaps | each AOI's time is spent |
| `snac` (+ area coverage) | the constraint model, with time budgets | grid viewpoints | an AOI's time is spent or its viewpoints are seen, a report, a belief moved by `belief_change` |

The selecting planners fly one AOI per plan (a receding horizon), so each choice sees the belief map
left by the last one. Options (`RunConfig.planner_options`) are `PlannerOptions`' fields.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from .coverage import GridCoverage
from .footprint import Footprint
from .lawnmower import BoustrophedonCoverage
from .registry import PlannerContext, planner
from .selection import BeliefGreedy, OptimisedSelection, SolverName
from .stages import StagedPlanner
from .state import ReplanTriggers
from .travel import AOITravel


class PlannerOptions(BaseModel):
    """Options of the selecting planners (unknown names are refused)."""

    model_config = ConfigDict(extra="forbid")

    solver: SolverName = Field("cpsat", description="AOI selection: cpsat, minizinc or greedy")
    time_limit_s: float = Field(0.5, gt=0, le=60, description="AOI selection: budget per objective (CP-SAT "
                                                              "deterministic s; MiniZinc s per phase)")
    overlap: float = Field(0.2, ge=0, lt=1, description="grid coverage: overlap of neighbouring lanes")
    lane_bias: float = Field(2.0, ge=1, description="grid coverage: cost of moving across the lanes vs along")
    belief_change: float | None = Field(0.2, gt=0, le=1, description="snac: replan when a belief moves this much")


def _options(context: PlannerContext) -> PlannerOptions:
    try:
        return PlannerOptions(**dict(context.options))
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ValueError(f"planner_options.{where}: {first['msg']}") from None


def _footprint(context: PlannerContext) -> Footprint:
    if context.footprint is None:
        raise ValueError("this planner needs the camera's footprint (PlannerContext.footprint)")
    return context.footprint


def _travel(context: PlannerContext) -> AOITravel:
    travel = AOITravel(context.mission, context.navigator)
    travel.warm()
    return travel


@planner("belief-greedy")
def belief_greedy(context: PlannerContext) -> StagedPlanner:
    """+ AOI selection: the AOI with the most expected EOIs per second next, swept whole by the lawnmower."""
    _options(context)
    cover = BoustrophedonCoverage(context.mission, context.navigator, context.swath_m, shift_revisits=True)
    return StagedPlanner(BeliefGreedy(_travel(context), cover), cover, context.navigator,
                         ReplanTriggers(plan_done=True), horizon=1)


@planner("optimised-lawnmower")
def optimised_lawnmower(context: PlannerContext) -> StagedPlanner:
    """+ optimisation: the constraint model picks the AOIs, their order and time; lawnmower sweeps."""
    opts = _options(context)
    cover = BoustrophedonCoverage(context.mission, context.navigator, context.swath_m, shift_revisits=True)
    select = OptimisedSelection(_travel(context), cover, opts.solver, opts.time_limit_s)
    return StagedPlanner(select, cover, context.navigator, ReplanTriggers(plan_done=True), horizon=1)


@planner("snac")
def snac(context: PlannerContext) -> StagedPlanner:
    """SNaC: the constraint model with grid coverage of what the camera has not yet seen."""
    opts = _options(context)
    cover = GridCoverage(context.mission, context.navigator, _footprint(context), opts.overlap, opts.lane_bias)
    select = OptimisedSelection(_travel(context), cover, opts.solver, opts.time_limit_s)
    return StagedPlanner(select, cover, context.navigator,
                         ReplanTriggers(plan_done=True, eoi_reported=True, belief_change=opts.belief_change),
                         horizon=1)
