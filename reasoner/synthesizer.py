"""The offline symbolic synthesizer: composes a program for a description from the tool API, no LLM.

It is the default reasoner and the fallback when an LLM fails. The program depends on the
description's shape only (its template), never on the attribute values, so it is cached and reused
like an LLM's: it classifies colour when the formula mentions colours, type when it mentions types.
"""

from __future__ import annotations

from collections.abc import Iterable

from mission.descriptions import Description

from .program import ENTRY, Program

MODEL_ID = "offline-synthesizer/1"


class SynthesisError(ValueError):
    """The registry lacks a tool the synthesizer cannot do without (find, project_to_3d)."""


def synthesize(description: Description, tools: Iterable[str]) -> Program:
    """A program for `description` using the tools available (`segment` and `track` are optional)."""
    have = set(tools)
    missing = [t for t in ("find", "project_to_3d") if t not in have]
    if missing:
        raise SynthesisError(f"the synthesizer needs the tools {', '.join(missing)}")
    colors = bool(description.colors) and "classify_object_attributes" in have
    types = bool(description.types) and "classify_object_types" in have
    lines = [
        f"def {ENTRY}(frame, query):",
        f'    """Candidates for a description of shape `{description.template}`: every `query.object_name` found,',
        f'    located in 3D{", with colour" if colors else ""}{" and type" if types else ""} distributions'
        f'{" and track ids" if "track" in have else ""}."""',
        "    detections = find(frame, query.object_name)",
    ]
    if "track" in have:
        lines.append("    track_ids = {t.detection: t.id for t in track(frame, detections)}")
    lines += ["    candidates = []", "    for detection in detections:", "        try:"]
    target = "segment(frame, detection)" if "segment" in have else "detection"
    lines += [f"            point = project_to_3d(frame, {target})",
              "        except ToolError:",
              "            continue  # no depth behind the mask: nothing to locate"]
    lines.append("        colors = classify_object_attributes(frame, detection, list(query.colors))" if colors
                 else "        colors = None")
    lines.append("        types = classify_object_types(frame, detection, list(query.types))" if types
                 else "        types = None")
    track_id = "track_ids.get(detection)" if "track" in have else "None"
    lines += [f"        candidates.append(Candidate(detection, point, colors, types, {track_id}))",
              "    return candidates", ""]
    return Program("\n".join(lines), source="synthesizer", provenance={"model": MODEL_ID})
