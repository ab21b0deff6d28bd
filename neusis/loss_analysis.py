"""Where a mission lost each EOI: a trace of its true car through the pipeline, and the first stage that failed.

For every EOI the `EOITrace` observer follows the true car frame by frame (never telling the agent):
  in view      its box centre or a roof corner projects into the image in front of the camera with nothing
               nearer on that pixel (the frame's depth there no more than `OCCLUSION_SLACK_M` short of the
               point), and the car spans at least `MIN_APPARENT_PX` pixels (its length at that depth)
  detected     some observation's box (grown by `BOX_MARGIN_PX`) holds such a pixel, or its 3D point lies within
               `mission.track_scoring.TRACK_MATCH_RADIUS_M` of the car (whatever the EOI's program made of it)
  attributes   the most probable colour and type of each such observation
  position     the distance of each such observation's 3D point to the car's box centre
and at the end the world-model object that stands for the car: of the objects within `MATCH_RADIUS_M` of it,
the one with most observations (else the nearest), its P(match) and most probable colour and type.

The stage of an EOI (`loss_stage`) is the first of these that failed, in pipeline order:
  found                 an online report lay within the scoring radius of the true car (as success counts)
  never in view         the camera never had the car in view
  not detected          in view, but no observation's box ever held it
  misclassified         detected, but the object's (else the observations') most probable colour or type is
                        not the car's: the attribute is named
  mislocalised          detected, but no object lies within the scoring radius (without world objects, as in
                        the rows without a world model: the looks' median distance is beyond it): by how much
  below threshold       an object stands for the car (without world objects: a look within the radius), but
                        its P(match) stayed below the report threshold
  reported too late     its P(match) reached the threshold, but the mission ended before the report rule made
                        the report (minimum observations, or no time left)
  reported wrongly      the car's object was good, yet the final report chose another car (a distractor)
"""

from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

from mission.scoring import MATCH_RADIUS_M

#: A car counts as in view only if its length spans at least this many pixels.
MIN_APPARENT_PX = 6.0
#: The frame's depth at a sample point's pixel may be this much shorter than the point's (the car's own body).
OCCLUSION_SLACK_M = 1.5
#: A detection box holds a sample point's pixel when within this margin (small boxes at range are a few px off).
BOX_MARGIN_PX = 3.0

STAGES = ("found", "never in view", "not detected", "misclassified", "mislocalised", "below threshold",
          "reported too late", "reported wrongly")


@dataclass
class EOITrace:
    """What happened to one EOI's true car (see the module docstring); JSON-ready with `asdict`."""

    eoi: str
    description: str
    car: str
    colour: str
    type: str
    frames_in_view: int = 0
    first_in_view_t: float | None = None
    frames_detected: int = 0
    first_detected_t: float | None = None
    colours: dict[str, int] = field(default_factory=dict)
    types: dict[str, int] = field(default_factory=dict)
    position_errors_m: list[float] = field(default_factory=list)
    looks_peak_p_match: float | None = None
    """The highest P(match) for the EOI of any look at the car (its observation's own, before any world model)."""
    object_id: int | None = None
    object_distance_m: float | None = None
    object_observations: int = 0
    object_colour: str | None = None
    object_type: str | None = None
    object_p_match: float | None = None
    object_peak_p_match: float | None = None
    report_object_id: int | None = None
    report_distance_m: float | None = None
    report_t: float | None = None
    found: bool = False
    found_t: float | None = None
    """When the first correct online report came (s)."""

    def document(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Stage:
    """The stage that lost an EOI (or `found`), and a few words on why."""

    name: str
    detail: str = ""

    def __str__(self) -> str:
        return self.name + (f" ({self.detail})" if self.detail else "")


def top_label(scores: Mapping[str, float] | None) -> str | None:
    """The label with the highest score or count (the first in name order on a tie); None for none."""
    return max(sorted(scores), key=lambda k: scores[k]) if scores else None


def _elsewhere(trace: EOITrace) -> str:
    """Where the final (offline) report for the EOI lies, when there is one: on another object N m away, or on
    the car although no online report was (success counts the online reports)."""
    if trace.report_distance_m is None:
        return ""
    if trace.report_distance_m <= MATCH_RADIUS_M:
        return "only the offline report lies on the car"
    return f"reported on another object {trace.report_distance_m:.0f} m away"


def loss_stage(trace: EOITrace, report_threshold: float, holds: Any = None) -> Stage:
    """The first pipeline stage at which `trace`'s EOI was lost, or `found`. `holds(colour, type)` tells
    whether a colour and type satisfy the EOI's description (default: equal to the car's). A final report on
    another object is named in the detail of the stages before `reported wrongly`."""
    stage = _first_failure(trace, report_threshold, holds)
    other = _elsewhere(trace)
    if stage.name in ("found", "reported wrongly") or not other:
        return stage
    return Stage(stage.name, "; ".join(x for x in (stage.detail, other) if x))


def _first_failure(trace: EOITrace, report_threshold: float, holds: Any) -> Stage:
    def satisfies(colour: str, car_type: str) -> bool:
        return holds(colour, car_type) if holds is not None else (colour, car_type) == (trace.colour, trace.type)

    if trace.found:
        return Stage("found", f"at {trace.found_t:.1f} s" if trace.found_t is not None else "")
    if trace.frames_in_view == 0:
        return Stage("never in view")
    if trace.frames_detected == 0:
        return Stage("not detected", f"in view in {trace.frames_in_view} frames")
    colour = trace.object_colour or top_label(trace.colours)
    car_type = trace.object_type or top_label(trace.types)
    wrong = []
    if colour is not None and not satisfies(colour, trace.type):
        wrong.append(f"colour {colour}, is {trace.colour}")
    if car_type is not None and not satisfies(trace.colour, car_type):
        wrong.append(f"type {car_type}, is {trace.type}")
    if wrong:
        return Stage("misclassified", "; ".join(wrong))
    if trace.object_id is None:
        err = statistics.median(trace.position_errors_m) if trace.position_errors_m else math.nan
        if trace.looks_peak_p_match is None or not err <= MATCH_RADIUS_M:
            return Stage("mislocalised", f"observations {err:.1f} m from the car (median)")
        # no world objects (mode "none"), looks on the car: judged by the looks' own P(match)
        p = peak = trace.looks_peak_p_match
    else:
        p = trace.object_p_match if trace.object_p_match is not None else 0.0
        peak = trace.object_peak_p_match if trace.object_peak_p_match is not None else p
    if peak < report_threshold:
        return Stage("below threshold", f"P(match) {p:.2f}, at most {peak:.2f} < {report_threshold:g}")
    # a final report at all: without world objects, a report anywhere; with them, one on some object
    if (trace.report_distance_m if trace.object_id is None else trace.report_object_id) is None:
        return Stage("reported too late", f"P(match) {peak:.2f} reached, no report by the end")
    if trace.object_id is None:
        return Stage("reported wrongly", f"a look on the car reached P(match) {peak:.2f}; the report lies "
                                         f"{trace.report_distance_m:.0f} m away")
    if trace.report_object_id != trace.object_id:
        where = f"{trace.report_distance_m:.0f} m away" if trace.report_distance_m is not None else "elsewhere"
        return Stage("reported wrongly", f"object {trace.report_object_id} {where} chosen over the car's object "
                                         f"{trace.object_id}")
    return Stage("reported wrongly", f"reported at {trace.report_distance_m:.1f} m from the car")


def stage_counts(stages: list[str]) -> Counter[str]:
    """Stages by name, in `STAGES` order (a stage name may carry a detail after ' (')."""
    c = Counter(s.split(" (")[0] for s in stages)
    return Counter({k: c[k] for k in STAGES if c[k]})


def loss_table(runs: list[dict[str, Any]], configs: list[str]) -> list[str]:
    """Markdown: per configuration, how many EOIs each stage holds (over the runs with a loss analysis)."""
    lost = [s for s in STAGES if s != "found"]
    lines = ["Loss analysis: the stage at which each EOI was lost (`neusis explain RUN --eoi ID`; "
             "neusis.loss_analysis), EOIs per stage over the runs.", "",
             "| config | EOIs | found | " + " | ".join(lost) + " |", "|---|---|---|" + "---|" * len(lost)]
    for c in configs:
        stages = [s for r in runs if r["config_name"] == c for s in (r.get("stages") or {}).values()]
        if not stages:
            continue
        n = stage_counts(stages)
        lines.append(f"| {c} | {len(stages)} | {n['found']} | " + " | ".join(str(n[s]) for s in lost) + " |")
    return lines
