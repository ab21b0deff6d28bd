"""`neusis suite list|write`: the named scenario suites of `neusis/suites.toml`."""

from __future__ import annotations

import argparse
from pathlib import Path

from .suites import get_suite, load_suites, write_suite


def add_suite_parser(sub: argparse._SubParsersAction) -> None:
    """Add `suite list` and `suite write`."""
    p = sub.add_parser("suite", help="list the named scenario suites or write one's scenario files",
                       description="Named, versioned scenario suites from evaluation seeds (neusis/suites.toml): "
                                   "standard, its clear and adverse halves, compound and smoke. Each scenario is "
                                   "regenerated and checked against the digest the suite recorded.")
    act = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    ls = act.add_parser("list", help="the suites, their sizes and conditions")
    ls.set_defaults(func=cmd_list)
    w = act.add_parser("write", help="write a suite's scenario files (SEED-WEATHER-TIME.json) into a folder")
    w.add_argument("name")
    w.add_argument("--out", required=True, type=Path)
    w.set_defaults(func=cmd_write)


def cmd_list(args: argparse.Namespace) -> int:
    for name, s in load_suites().items():
        conditions = ", ".join(f"{c} {n}" for c, n in s.conditions.items())
        eois = sorted({e.eois for e in s.entries})
        print(f"{name} (v{s.version}, {len(s.entries)} scenarios, {eois[0]}-{eois[-1]} EOIs): {s.description}\n"
              f"    {conditions}")
    return 0


def cmd_write(args: argparse.Namespace) -> int:
    suite = get_suite(args.name)
    paths = write_suite(suite, args.out)
    print(f"suite {suite.name} v{suite.version}: {len(paths)} scenarios in {args.out}")
    return 0
