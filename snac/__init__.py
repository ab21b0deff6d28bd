"""SNaC: planners composed of Selection, Navigation and Coverage stages, the registry, and the baseline lawnmower."""

from .lawnmower import (BoustrophedonCoverage, LawnmowerPlanner, ListedOrder, RandomOrder, boustrophedon, lane_angle,
                        lawnmower, sweep_lanes, swath_width)
from .navigation import NavigationError, Navigator
from .planner import TRANSIT, Plan, Planner
from .registry import PlannerContext, planner, planners
from .stages import AOIVisit, Coverage, Navigation, Selection, StagedPlanner, truncate
from .state import (BELIEF_CHANGED, EOI_REPORTED, PLAN_DONE, START, TRIGGERS, PlanningState, ReplanTriggers,
                    prior_state)

__all__ = [
    "AOIVisit", "BELIEF_CHANGED", "BoustrophedonCoverage", "Coverage", "EOI_REPORTED", "LawnmowerPlanner", "ListedOrder",
    "Navigation", "NavigationError", "Navigator", "PLAN_DONE", "Plan", "Planner", "PlannerContext", "PlanningState",
    "RandomOrder", "ReplanTriggers", "START", "Selection", "StagedPlanner", "TRANSIT", "TRIGGERS", "boustrophedon",
    "lane_angle", "lawnmower", "planner", "planners", "prior_state", "swath_width", "sweep_lanes", "truncate",
]
