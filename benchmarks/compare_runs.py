"""Compare two bench directories run by run: every difference in metrics.json, report.json and eois.json.

    python benchmarks/compare_runs.py BEFORE_DIR AFTER_DIR [--ignore KEY ...] [--events]

Both directories are `neusis bench --out` folders (runs/<config>/<scenario>/). The fields that depend
on the machine (`neusis.observers.metrics.MACHINE_KEYS`: wall time, frame rate, component times, peak
memory) are ignored; `--ignore` adds more keys.
`--events` also compares events.jsonl line by line (without `grid_ms`); `--common` skips runs that
only one directory has. Prints every difference
as `config/scenario file: path: before -> after`, then a summary; exits 1 when anything differs.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from neusis.run_compare import WALL_CLOCK, compare


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("before", type=Path)
    p.add_argument("after", type=Path)
    p.add_argument("--ignore", nargs="*", default=[], help="more keys to skip (anywhere in the files)")
    p.add_argument("--events", action="store_true", help="compare events.jsonl too")
    p.add_argument("--common", action="store_true", help="compare only the runs in both (a subset rerun)")
    a = p.parse_args(argv)
    for d in (a.before, a.after):
        if not (d / "runs").is_dir():
            print(f"compare_runs: error: {d}: not a bench directory (no runs/ folder)", file=sys.stderr)
            return 2
    return 1 if compare(a.before, a.after, frozenset(WALL_CLOCK) | set(a.ignore), a.events, a.common) else 0


if __name__ == "__main__":
    sys.exit(main())
