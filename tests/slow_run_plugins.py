"""Loop observers that make a tick slow (a plugin module for `neusis run` in a subprocess): one sleeps in a
blocking call, one spins in Python, each after leaving a marker file in the run directory."""

from __future__ import annotations

import time
from pathlib import Path

from neusis.loop import LoopObserver, Tick
from neusis.observers import ObserverContext, observer

#: How long the slow tick lasts (much longer than any test waits for it).
SLOW_TICK_S = 300.0
#: The marker file the slow tick writes into the run directory when it begins.
MARKER = "slow-tick-began"


class SlowTick(LoopObserver):
    """The first tick takes SLOW_TICK_S: asleep (a blocking call) or spinning (Python code)."""

    def __init__(self, out: Path, spin: bool) -> None:
        self.marker = out / MARKER
        self.spin = spin

    def on_tick(self, tick: Tick) -> None:
        if self.marker.exists():
            return
        self.marker.write_text(f"{time.time()}\n")
        end = time.monotonic() + SLOW_TICK_S
        if not self.spin:
            time.sleep(SLOW_TICK_S)
        while self.spin and time.monotonic() < end:
            pass


@observer("test-slow-sleep")
def slow_sleep(context: ObserverContext) -> SlowTick:
    """The first tick sleeps for SLOW_TICK_S (a blocking call)."""
    return SlowTick(context.out, spin=False)


@observer("test-slow-spin")
def slow_spin(context: ObserverContext) -> SlowTick:
    """The first tick spins in Python for SLOW_TICK_S."""
    return SlowTick(context.out, spin=True)
