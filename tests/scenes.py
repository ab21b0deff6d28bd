"""Small scenes for tests: a bare world (no generated neighbourhood) with the given cars; short generated ones."""

from __future__ import annotations

from pathlib import Path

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


def short_scenario_files(folder: Path, seeds: tuple[int, ...], limit_s: float) -> Path:
    """Generated scenarios of the given seeds with their time limit cut to `limit_s`, as folder/s<seed>.json."""
    folder.mkdir(parents=True)
    for seed in seeds:
        s = mission.generate_scenario(mission.GeneratorRequest(seed=seed))
        mission.save_scenario(s.model_copy(update={"mission": s.mission.model_copy(update={"time_limit_s": limit_s})}),
                              folder / f"s{seed}.json")
    return folder
