"""SNaC: AOI Selection, Navigation and Coverage planners, plus the baseline lawnmower."""

from .lawnmower import LawnmowerPlanner, boustrophedon, lane_angle, sweep_lanes, swath_width
from .navigation import NavigationError, Navigator
from .planner import TRANSIT, Plan, Planner

__all__ = [
    "LawnmowerPlanner", "NavigationError", "Navigator", "Plan", "Planner", "TRANSIT", "boustrophedon",
    "lane_angle", "swath_width", "sweep_lanes",
]
