"""What a reasoner program is, what it receives and returns, and how it fails.

A program is Python source defining `find_eoi(frame, query)`; it calls the tools and returns a
list of `Candidate`s. `query` (an `EOIQuery`) carries the EOI's attributes, so one program serves
every description of the same shape ("a red SUV" and "a blue sedan").
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Literal

from mission.descriptions import Description
from mission.vocabulary import CAR_COLORS, CAR_TYPES
from tools.types import Detection, Point3D, ScoredLabels

ENTRY = "find_eoi"
#: The entry function's arguments: the frame and the `EOIQuery`.
ENTRY_ARGS = ("frame", "query")

ErrorKind = Literal["syntax", "validation", "runtime", "tool", "timeout", "memory", "return_type", "crash"]


@dataclass(frozen=True)
class EOIQuery:
    """The EOI a program looks for: what to `find`, the labels to classify over, and the formula.

    `colors` and `types` are the whole vocabulary (the world model wants full distributions);
    `mentioned_colors`/`mentioned_types` are those the description names; `formula` is its
    sympy text, e.g. "color_red & type_suv" (the system evaluates it, programs need not)."""

    eoi_id: str
    description: str
    formula: str
    mentioned_colors: tuple[str, ...]
    mentioned_types: tuple[str, ...]
    object_name: str = "car"
    colors: tuple[str, ...] = CAR_COLORS
    types: tuple[str, ...] = CAR_TYPES

    @classmethod
    def from_description(cls, eoi_id: str, d: Description) -> "EOIQuery":
        return cls(eoi_id, d.text, d.formula_text, d.colors, d.types)


@dataclass(frozen=True)
class Candidate:
    """One object a program reports for its EOI: the detection, its 3D point, the attribute
    distributions it measured (None when not measured) and its track id (None when untracked)."""

    detection: Detection
    point: Point3D
    colors: ScoredLabels | None = None
    types: ScoredLabels | None = None
    track_id: int | None = None

    def __post_init__(self) -> None:
        checks = [("detection", self.detection, Detection), ("point", self.point, Point3D)]
        for name, value, kind in checks:
            if not isinstance(value, kind):
                raise TypeError(f"Candidate.{name} must be a {kind.__name__}, got {type(value).__name__}")
        for name, value in (("colors", self.colors), ("types", self.types)):
            if value is not None and not isinstance(value, ScoredLabels):
                raise TypeError(f"Candidate.{name} must be ScoredLabels or None, got {type(value).__name__}")
        if self.track_id is not None and (not isinstance(self.track_id, int) or isinstance(self.track_id, bool)):
            raise TypeError(f"Candidate.track_id must be an int or None, got {type(self.track_id).__name__}")


@dataclass(frozen=True)
class ProgramError:
    """Why a program was rejected or failed: kind, exception type, line in the program (if known), message."""

    kind: ErrorKind
    type: str
    message: str
    line: int | None = None

    def __str__(self) -> str:
        where = f" (line {self.line})" if self.line else ""
        return f"{self.kind}: {self.type}{where}: {self.message}"

    def feedback(self) -> str:
        """The error as the LLM is told about it."""
        return f"Your program failed: {self}. Fix it and answer with the whole corrected program."


@dataclass(frozen=True)
class Program:
    """Validated-or-not program source, its entry function and where it came from."""

    code: str
    source: str = "user"
    entry: str = ENTRY
    provenance: dict[str, object] = field(default_factory=dict, compare=False)

    @property
    def digest(self) -> str:
        return hashlib.sha256(self.code.encode()).hexdigest()[:16]
