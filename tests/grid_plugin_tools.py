"""A counting `find` backend for the GRiD tests: wraps the oracle and counts its calls in the shared store."""

import time

from mission.frame import Frame
from tools import Detection, ToolResources, backend
from tools.backends.oracle import OracleFind, OracleOptions


@backend("find", "counting", options=OracleOptions)
class CountingFind:
    """The oracle's find, counting calls in `resources.shared['find_calls']`."""

    def __init__(self, options: OracleOptions | None, resources: ToolResources) -> None:
        self.inner = OracleFind(options, resources)
        self.shared = resources.shared
        self.shared["find_calls"] = 0

    def __call__(self, frame: Frame, object_name: str) -> list[Detection]:
        self.shared["find_calls"] += 1
        time.sleep(self.shared.get("find_sleep_s", 0.0))  # a slow detector, when a test asks for one
        return self.inner(frame, object_name)
