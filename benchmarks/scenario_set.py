"""Write a folder of evaluation scenarios, half clear day and half adverse, for `neusis bench --scenarios`.

    .venv/bin/python benchmarks/scenario_set.py --out DIR [--first 50200] [--count 24]

The first half of the seeds (from --first) is clear day; the second half cycles through fog/day,
snow/day, rain/day, clear/dusk, clear/night and fog/dusk. Files are named SEED-WEATHER-TIME.json
(the generator is deterministic: the same command writes the same bytes).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mission import EVALUATION_SEEDS, GeneratorRequest, atomic_write_text, generate_scenario, scenario_json

ADVERSE = (("fog", "day"), ("snow", "day"), ("rain", "day"), ("clear", "dusk"), ("clear", "night"), ("fog", "dusk"))


def conditions(count: int) -> list[tuple[str, str]]:
    """The condition of each of `count` scenarios: the first half clear day, then the adverse cycle."""
    half = count // 2
    return [("clear", "day")] * half + [ADVERSE[i % len(ADVERSE)] for i in range(count - half)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--first", type=int, default=50200)
    ap.add_argument("--count", type=int, default=24)
    args = ap.parse_args(argv)
    seeds = range(args.first, args.first + args.count)
    bad = [s for s in seeds if s not in EVALUATION_SEEDS]
    if bad:
        raise SystemExit(f"scenario_set: {bad[0]}.. are not evaluation seeds")
    args.out.mkdir(parents=True, exist_ok=True)
    for seed, (weather, tod) in zip(seeds, conditions(args.count)):
        scenario = generate_scenario(GeneratorRequest(seed=seed, weather=weather, time_of_day=tod))  # type: ignore[arg-type]
        atomic_write_text(args.out / f"{seed}-{weather}-{tod}.json", scenario_json(scenario))
    print(f"scenario_set: {args.count} scenarios in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
