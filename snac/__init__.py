"""SNaC: planners composed of Selection, Navigation and Coverage stages, the registry, the baseline lawnmower and
the constraint-model AOI selection with grid coverage."""

from .coverage import GridCoverage
from .footprint import Footprint
from .lawnmower import (BoustrophedonCoverage, LawnmowerPlanner, ListedOrder, RandomOrder, boustrophedon, lane_angle,
                        lawnmower, sweep_lanes, swath_width)
from .navigation import NavigationError, Navigator
from .planner import TRANSIT, Plan, Planner
from .planners import PlannerOptions
from .registry import PlannerContext, planner, planners
from .selection import (BeliefGreedy, OptimisedSelection, SelectionProblem, SelectionResult, build_problem,
                        minizinc_solvers, solve_cpsat, solve_greedy, solve_minizinc)
from .stages import AOIVisit, Coverage, Navigation, Selection, StagedPlanner, truncate
from .travel import AOITravel
from .state import (BELIEF_CHANGED, EOI_REPORTED, PLAN_DONE, START, TRIGGERS, PlanningState, ReplanTriggers,
                    prior_state)

__all__ = [
    "AOITravel", "AOIVisit", "BELIEF_CHANGED", "BeliefGreedy", "BoustrophedonCoverage", "Coverage", "EOI_REPORTED",
    "Footprint", "GridCoverage", "LawnmowerPlanner", "ListedOrder", "Navigation", "NavigationError", "Navigator",
    "OptimisedSelection", "PLAN_DONE", "Plan", "Planner", "PlannerContext", "PlannerOptions", "PlanningState",
    "RandomOrder", "ReplanTriggers", "START", "Selection", "SelectionProblem", "SelectionResult", "StagedPlanner",
    "TRANSIT", "TRIGGERS", "boustrophedon", "build_problem", "lane_angle", "lawnmower", "minizinc_solvers", "planner",
    "planners", "prior_state", "solve_cpsat", "solve_greedy", "solve_minizinc", "swath_width", "sweep_lanes",
    "truncate",
]
