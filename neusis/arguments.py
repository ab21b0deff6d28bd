"""Shared by the commands: argument parsers (seed lists, WEATHER/TIME conditions, sizes, counts) and exit codes."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from typing import get_args

from mission.schema import TimeOfDay, Weather

#: A command that a signal ended exits with 128 + the signal's number, as a shell says (130 SIGINT, 143 SIGTERM).
SIGNAL_EXIT_BASE = 128

WEATHERS: tuple[str, ...] = get_args(Weather)
TIMES_OF_DAY: tuple[str, ...] = get_args(TimeOfDay)
#: Conditions the evaluations use when neither --weather, --time-of-day nor --conditions is given.
DEFAULT_CONDITIONS: tuple[tuple[str, str], ...] = (("clear", "day"), ("fog", "day"), ("rain", "day"),
                                                   ("snow", "day"), ("clear", "dusk"), ("clear", "night"))


def parse_seeds(text: str) -> list[int]:
    """'50000..50003' (inclusive), '50000,50002' or a mix of both."""
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if ".." in part:
                a, b = (int(v) for v in part.split(".."))
                if b < a:
                    raise argparse.ArgumentTypeError(f"empty seed range '{part}'")
                out += range(a, b + 1)
            elif part:
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not seeds such as 50000..50003 or 50000,50001") from None
    if not out:
        raise argparse.ArgumentTypeError("no seeds given")
    return list(dict.fromkeys(out))


def choices(allowed: Sequence[str]) -> Callable[[str], list[str]]:
    """A parser of comma lists whose items must be among `allowed`."""
    def parse(text: str) -> list[str]:
        items = [v.strip() for v in text.split(",") if v.strip()]
        bad = [v for v in items if v not in allowed]
        if bad or not items:
            raise argparse.ArgumentTypeError(f"'{text}': choose from {', '.join(allowed)} (comma-separated)")
        return list(dict.fromkeys(items))
    return parse


def parse_conditions(text: str) -> list[tuple[str, str]]:
    """A WEATHER/TIME comma list (e.g. clear/day,fog/day) as (weather, time) pairs."""
    out = []
    for part in (p.strip() for p in text.split(",") if p.strip()):
        w, _, t = part.partition("/")
        if w not in WEATHERS or t not in TIMES_OF_DAY:
            raise argparse.ArgumentTypeError(f"'{part}' is not WEATHER/TIME such as fog/day "
                                             f"(weather: {', '.join(WEATHERS)}; time: {', '.join(TIMES_OF_DAY)})")
        out.append((w, t))
    if not out:
        raise argparse.ArgumentTypeError("no conditions given")
    return list(dict.fromkeys(out))


def parse_size(text: str) -> tuple[int, int]:
    """'320x240' as (width, height)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not WIDTHxHEIGHT such as 320x240") from None
    if not (8 <= w <= 4096 and 8 <= h <= 4096):
        raise argparse.ArgumentTypeError(f"size {text} is outside 8x8..4096x4096")
    return w, h


def positive(text: str) -> int:
    """An integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {v}")
    return v


def names(text: str) -> list[str]:
    """A comma list of names."""
    return [v.strip() for v in text.split(",") if v.strip()]


def conditions_from(args: argparse.Namespace) -> list[tuple[str, str]]:
    """--conditions, else the product of --weather and --time-of-day, else DEFAULT_CONDITIONS."""
    if args.conditions:
        return list(args.conditions)
    if args.weather is None and args.time_of_day is None:
        return list(DEFAULT_CONDITIONS)
    return [(w, t) for w in (args.weather or ["clear"]) for t in (args.time_of_day or ["day"])]
