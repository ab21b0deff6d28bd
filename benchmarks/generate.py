"""Scenario generation benchmark: time per scenario (median, max) and byte-for-byte determinism.

    .venv/bin/python benchmarks/generate.py [--first 50000] [--count 50] [--out FILE]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from mission import GeneratorRequest, generate_scenario, scenario_json
from neusis.provenance import recorded


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--first", type=int, default=50000)
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--out", type=Path, help="also write what is printed to this results file, with date, machine and command")
    args = ap.parse_args()
    with recorded(args.out, "Scenario generation benchmark"):
        run(args)


def run(args: argparse.Namespace) -> None:
    """Measure and print (scenario generation benchmark)."""
    times, same, texts = [], 0, set()
    for seed in range(args.first, args.first + args.count):
        t0 = time.perf_counter()
        a = scenario_json(generate_scenario(GeneratorRequest(seed=seed)))
        times.append(time.perf_counter() - t0)
        b = scenario_json(generate_scenario(GeneratorRequest(seed=seed)))
        same += a == b
        texts.add(a)
    print(f"scenario generation, seeds {args.first}..{args.first + args.count - 1}: "
          f"median {statistics.median(times) * 1000:.0f} ms, max {max(times) * 1000:.0f} ms per scenario")
    print(f"determinism: {same}/{args.count} seeds gave byte-identical JSON twice; "
          f"{len(texts)}/{args.count} distinct scenarios")


if __name__ == "__main__":
    main()
