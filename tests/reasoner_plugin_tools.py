"""A plugin tool for the reasoner tests: adding it changes the API description, hence the cache key."""

from mission.frame import Frame
from tools import Detection, tool


@tool
def box_area(frame: Frame, detection: Detection) -> float:
    """Area of the detection's box in pixels."""
    return detection.width * detection.height
