"""How long torch's OpenMP threads spin after a parallel region before they sleep (GNU libgomp, which torch's
Linux wheels ship): briefly, so that CarNet's idle thread leaves the cores to the rest of a mission."""

from __future__ import annotations

import os
import sys

#: Spins of libgomp's busy-wait before a thread sleeps: about 0.3 ms on the project's machines. libgomp's
#: default, 300,000 (about 10 ms there), keeps CarNet's second thread spinning after every forward pass,
#: through the gap until the next frame: 54-60 ms of CPU per 320x240 pass against 45-47 ms with this
#: value, and the same 22-24 ms of wall time (20 ms gaps between passes, 2 threads; issue 16, 2026-12-24).
#: The gaps between the layers of one pass are far shorter, so the threads still wait for them spinning.
SPIN_COUNT = 10_000
#: The variables that decide libgomp's wait; one already set by the user is left alone.
_POLICY_VARIABLES = ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY")


def spin_briefly() -> bool:
    """Set GOMP_SPINCOUNT to `SPIN_COUNT` for this process, before torch (and its libgomp) loads: libgomp reads
    its environment once, when it loads. False, changing nothing, when torch is already loaded or the user set
    GOMP_SPINCOUNT or OMP_WAIT_POLICY. Which waits the threads make never changes what they compute."""
    if "torch" in sys.modules or any(v in os.environ for v in _POLICY_VARIABLES):
        return False
    os.environ["GOMP_SPINCOUNT"] = str(SPIN_COUNT)
    return True
