"""Write a folder of evaluation (or training) scenarios, half clear day and half adverse, for `neusis bench --scenarios`.

    .venv/bin/python benchmarks/scenario_set.py --out DIR [--first 50200] [--count 24] [--training]

`--training` draws from the training seeds instead (below 50000; `--first` then defaults to 3000, a range
no other training set uses: CarNet trains on 0-63, the calibration on 1000-1003, the replay sweep on
2000-2020), for choosing settings without touching the evaluation seeds.

The first half of the seeds (from --first) is clear day; the second half cycles through fog/day,
snow/day, rain/day, clear/dusk, clear/night and fog/dusk. Files are named SEED-WEATHER-TIME.json
(the generator is deterministic: the same command writes the same bytes).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mission import EVALUATION_SEEDS, TRAINING_SEEDS, GeneratorRequest, atomic_write_text, generate_scenario, scenario_json

ADVERSE = (("fog", "day"), ("snow", "day"), ("rain", "day"), ("clear", "dusk"), ("clear", "night"), ("fog", "dusk"))


def conditions(count: int) -> list[tuple[str, str]]:
    """The condition of each of `count` scenarios: the first half clear day, then the adverse cycle."""
    half = count // 2
    return [("clear", "day")] * half + [ADVERSE[i % len(ADVERSE)] for i in range(count - half)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--first", type=int)
    ap.add_argument("--count", type=int, default=24)
    ap.add_argument("--training", action="store_true", help="training seeds (default first 3000)")
    args = ap.parse_args(argv)
    first = args.first if args.first is not None else (3000 if args.training else 50200)
    seeds = range(first, first + args.count)
    allowed, kind = (TRAINING_SEEDS, "training") if args.training else (EVALUATION_SEEDS, "evaluation")
    bad = [s for s in seeds if s not in allowed]
    if bad:
        raise SystemExit(f"scenario_set: {bad[0]}.. are not {kind} seeds")
    args.out.mkdir(parents=True, exist_ok=True)
    for seed, (weather, tod) in zip(seeds, conditions(args.count)):
        scenario = generate_scenario(GeneratorRequest(seed=seed, weather=weather, time_of_day=tod))  # type: ignore[arg-type]
        atomic_write_text(args.out / f"{seed}-{weather}-{tod}.json", scenario_json(scenario))
    print(f"scenario_set: {args.count} scenarios in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
