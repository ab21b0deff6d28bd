"""Two bench folders compared run by run: every difference in metrics.json, report.json and eois.json (and
events.jsonl).

The fields that depend on the machine (`neusis.observers.metrics.MACHINE_KEYS`: wall time, frame rate,
component times, peak memory; and the frame events' `grid_ms`) are left out of the comparison by the
default ignore set `WALL_CLOCK`.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .observers.metrics import MACHINE_KEYS

WALL_CLOCK = (*MACHINE_KEYS, "grid_ms")  # grid_ms: the frame events' GRiD wall time
FILES = ("metrics.json", "report.json", "eois.json")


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
