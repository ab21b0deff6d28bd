"""A prefetching `find` backend for the sandbox tests: the classical find, whose labels say what it was told early."""

import time

from mission.frame import Frame
from tools import Detection, ToolResources, backend
from tools.backends.classical import ClassicalFind, ClassicalOptions


@backend("find", "prefetching", options=ClassicalOptions)
class PrefetchingFind:
    """The classical find, each detection labelled "early/N" when the frame was prefetched (else "late/N"),
    N the frames prefetched so far; a search for "slow car" takes 1 s."""

    def __init__(self, options: ClassicalOptions | None, resources: ToolResources) -> None:
        self.inner = ClassicalFind(options, resources)
        self.prefetched: list[Frame] = []

    def prefetch(self, frame: Frame) -> None:
        self.prefetched.append(frame)

    def __call__(self, frame: Frame, object_name: str) -> list[Detection]:
        if object_name == "slow car":
            time.sleep(1.0)  # time enough for the parent's prefetch to arrive, on a loaded machine too
        when = "early" if any(f is frame for f in self.prefetched) else "late"
        return [Detection(d.box, d.score, f"{when}/{len(self.prefetched)}") for d in self.inner(frame, "car")]
