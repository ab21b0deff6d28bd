"""Small hand-placed scenes for tests: a bare world (no generated neighbourhood) with the given cars."""

from __future__ import annotations

import mission


def bare_scenario(cars: list[dict], weather: str = "clear", tod: str = "day") -> mission.Scenario:
    """One 100 m AOI around the origin, EOI "e" = "a red SUV" whose truth is the first car."""
    return mission.parse_scenario({
        "format": "neusis-scenario/1",
        "mission": {"start": {"x": 0, "y": 0}, "eois": [{"id": "e", "description": "a red SUV"}],
                    "aois": [{"id": "a", "polygon": [[-50, -50], [50, -50], [50, 50], [-50, 50]], "priors": {"e": 1}}]},
        "world": {"seed": 3, "generate": False, "weather": weather, "time_of_day": tod, "cars": cars},
        "truth": {"e": cars[0]["id"]} if cars else {},
    })
