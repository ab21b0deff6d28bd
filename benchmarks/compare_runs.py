"""Compare two bench directories run by run: every difference in metrics.json and report.json.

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
import json
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from neusis.observers.metrics import MACHINE_KEYS

WALL_CLOCK = (*MACHINE_KEYS, "grid_ms")  # grid_ms: the frame events' GRiD wall time
FILES = ("metrics.json", "report.json")


def differences(a: Any, b: Any, ignore: frozenset[str], path: str = "") -> Iterator[tuple[str, Any, Any]]:
    """(path, before, after) for every leaf where two JSON values differ; keys in `ignore` are skipped."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if k in ignore:
                continue
            where = f"{path}.{k}" if path else str(k)
            if k not in a:
                yield where, "<absent>", b[k]
            elif k not in b:
                yield where, a[k], "<absent>"
            else:
                yield from differences(a[k], b[k], ignore, where)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield f"{path}[len]", len(a), len(b)
        for i, (x, y) in enumerate(zip(a, b)):
            yield from differences(x, y, ignore, f"{path}[{i}]")
    elif a != b or type(a) is not type(b):
        yield path, a, b


def _runs(root: Path) -> set[str]:
    return {str(p.parent.relative_to(root / "runs")) for p in (root / "runs").glob("*/*/metrics.json")}


def _events(path: Path) -> list[Any]:
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def compare(before: Path, after: Path, ignore: frozenset[str], events: bool = False, common: bool = False,
            out: Any = sys.stdout) -> int:
    """Print the differences between two bench directories; the number of differing leaves."""
    ra, rb = _runs(before), _runs(after)
    n = 0
    for run in [] if common else sorted(ra ^ rb):
        print(f"{run}: only in {'before' if run in ra else 'after'}", file=out)
        n += 1
    same_runs = 0
    for run in sorted(ra & rb):
        diff_here = 0
        for name in FILES + (("events.jsonl",) if events else ()):
            pa, pb = before / "runs" / run / name, after / "runs" / run / name
            if name.endswith(".jsonl"):
                va, vb = _events(pa), _events(pb)
            else:
                va = json.loads(pa.read_text(encoding="utf-8")) if pa.is_file() else None
                vb = json.loads(pb.read_text(encoding="utf-8")) if pb.is_file() else None
            for where, x, y in differences(va, vb, ignore):
                print(f"{run} {name}: {where}: {json.dumps(x)[:200]} -> {json.dumps(y)[:200]}", file=out)
                diff_here += 1
        n += diff_here
        same_runs += diff_here == 0
    print(f"compare: {len(ra & rb)} runs in both, {same_runs} identical, {len(ra ^ rb)} in one only, "
          f"{n} differences", file=out)
    return n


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
