"""Typed values at the tool API's boundary: detections, masks, scored labels, tracks, 3D points."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

Box = tuple[float, float, float, float]
"""Pixel box (x0, y0, x1, y1): x right, y down, edges in pixel units (pixel u spans [u, u + 1))."""


def _check_box(box: Box) -> Box:
    if len(box) != 4 or not all(math.isfinite(float(v)) for v in box):
        raise ValueError(f"box must be 4 finite numbers (x0, y0, x1, y1), got {box!r}")
    x0, y0, x1, y1 = (float(v) for v in box)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"box must have x1 > x0 and y1 > y0, got {box!r}")
    return (x0, y0, x1, y1)


def box_iou(a: Box, b: Box) -> float:
    """Intersection over union of two pixel boxes."""
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


@dataclass(frozen=True)
class Detection:
    """An object found in a frame: its pixel box, a confidence in [0, 1] and what was asked for."""

    box: Box
    score: float
    label: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "box", _check_box(self.box))
        if not (isinstance(self.score, (int, float)) and math.isfinite(self.score) and 0.0 <= self.score <= 1.0):
            raise ValueError(f"detection score must be in [0, 1], got {self.score!r}")
        if not isinstance(self.label, str):
            raise ValueError(f"detection label must be a string, got {type(self.label).__name__}")

    @property
    def centre(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.box
        return ((x0 + x1) / 2, (y0 + y1) / 2)

    @property
    def width(self) -> float:
        return self.box[2] - self.box[0]

    @property
    def height(self) -> float:
        return self.box[3] - self.box[1]

    def iou(self, other: "Detection") -> float:
        return box_iou(self.box, other.box)


@dataclass(frozen=True, eq=False)
class Mask:
    """A binary pixel mask (H x W bool) of one object."""

    pixels: np.ndarray

    def __post_init__(self) -> None:
        if not isinstance(self.pixels, np.ndarray) or self.pixels.ndim != 2 or self.pixels.dtype != np.bool_:
            raise ValueError(f"mask must be a 2-D bool array, got {getattr(self.pixels, 'dtype', type(self.pixels))} "
                             f"{getattr(self.pixels, 'shape', '')}")
        view = self.pixels.view()
        view.flags.writeable = False  # values at the tool boundary are immutable
        object.__setattr__(self, "pixels", view)

    @property
    def area(self) -> int:
        return int(self.pixels.sum())

    def _bounds(self) -> tuple[int, int, int, int] | None:
        """(x0, y0, x1, y1) of the set pixels, ends exclusive; None when there is none."""
        rows = np.flatnonzero(np.any(self.pixels, axis=1))
        if not len(rows):
            return None
        cols = np.flatnonzero(np.any(self.pixels, axis=0))
        return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1

    @property
    def box(self) -> Box | None:
        """Tight pixel box of the mask, None when it is empty."""
        b = self._bounds()
        return None if b is None else (float(b[0]), float(b[1]), float(b[2]), float(b[3]))

    def nonzero(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows and columns of the set pixels in row-major order, as `np.nonzero(pixels)`, searched within the
        mask's box (a 2-D `np.nonzero` of a whole 320x240 mask takes nine times as long)."""
        b = self._bounds()
        if b is None:
            return np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp)
        x0, y0, x1, y1 = b
        v, u = np.nonzero(self.pixels[y0:y1, x0:x1])
        return v + y0, u + x0


@dataclass(frozen=True)
class ScoredLabels(Mapping[str, float]):
    """A probability for each label, summing to 1 (e.g. colour -> probability)."""

    probs: Mapping[str, float]

    def __post_init__(self) -> None:
        if not self.probs:
            raise ValueError("scored labels need at least one label")
        values = [float(v) for v in self.probs.values()]
        if not all(math.isfinite(v) and -1e-9 <= v <= 1 + 1e-9 for v in values):
            raise ValueError(f"probabilities must be in [0, 1], got {dict(self.probs)!r}")
        if abs(sum(values) - 1.0) > 1e-6:
            raise ValueError(f"probabilities must sum to 1, got {sum(values):.6f}")
        if not all(isinstance(k, str) for k in self.probs):
            raise ValueError("labels must be strings")
        object.__setattr__(self, "probs", MappingProxyType({str(k): float(v) for k, v in self.probs.items()}))

    def __reduce__(self) -> tuple[Any, ...]:
        return (ScoredLabels, (dict(self.probs),))

    @classmethod
    def from_scores(cls, labels: list[str], scores: np.ndarray | list[float], temperature: float = 1.0) -> "ScoredLabels":
        """Softmax of raw scores (logits) over the labels."""
        s = np.asarray(scores, dtype=np.float64) / temperature
        if s.shape != (len(labels),):
            raise ValueError(f"{len(labels)} labels but scores of shape {s.shape}")
        e = np.exp(s - s.max())
        p = e / e.sum()
        return cls({lab: float(v) for lab, v in zip(labels, p)})

    def __getitem__(self, label: str) -> float:
        return self.probs[label]

    def __iter__(self) -> Iterator[str]:
        return iter(self.probs)

    def __len__(self) -> int:
        return len(self.probs)

    def best(self) -> tuple[str, float]:
        """The most probable label and its probability."""
        label = max(self.probs, key=self.probs.__getitem__)
        return label, self.probs[label]


@dataclass(frozen=True)
class Track:
    """A tracked object: a stable id, its current box, frames since first seen, and this frame's match."""

    id: int
    box: Box
    age: int
    hits: int
    time_since_update: int = 0
    detection: Detection | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "box", _check_box(self.box))


def _symmetric_psd(cov: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether a 3 x 3 matrix is symmetric (to `tol`) positive semi-definite (smallest eigenvalue >= -tol).
    Leading minors all positive (Sylvester) decide most cases without a LAPACK call."""
    (a, b, c), (b2, d, e), (c2, e2, f) = cov.tolist()
    if max(abs(b - b2), abs(c - c2), abs(e - e2)) > tol:
        return False
    if a > 0 and a * d - b * b > 0 and a * (d * f - e * e) - b * (b * f - c * e) + c * (b * e - c * d) > 0:
        return True
    return bool(np.linalg.eigvalsh(cov)[0] >= -tol)


@dataclass(frozen=True, eq=False)
class Point3D:
    """An ENU position (m) with its 3 x 3 covariance (m^2), from `n_points` depth samples.

    `samples` (optional, N x 3 float32) is a thinned copy of the masked depth points the position was
    computed from, outliers included, so that the world model can drop infeasible ones and re-centre."""

    xyz: np.ndarray
    cov: np.ndarray
    n_points: int = 1
    method: str = ""
    extras: Mapping[str, float] = field(default_factory=dict)
    samples: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.n_points, int) or isinstance(self.n_points, bool) or self.n_points < 0:
            raise ValueError(f"Point3D n_points must be a non-negative int, got {self.n_points!r}")
        if not isinstance(self.method, str):
            raise ValueError(f"Point3D method must be a string, got {type(self.method).__name__}")
        if not isinstance(self.extras, Mapping) or not all(
                isinstance(k, str) and isinstance(v, (int, float)) and not isinstance(v, bool)
                for k, v in self.extras.items()):
            raise ValueError("Point3D extras must map strings to numbers")
        object.__setattr__(self, "extras", MappingProxyType({k: float(v) for k, v in self.extras.items()}))
        xyz = np.asarray(self.xyz, dtype=np.float64).reshape(3)
        cov = np.asarray(self.cov, dtype=np.float64).reshape(3, 3)
        if not math.isfinite(float(xyz.sum()) + float(cov.sum())):  # (one cheap test: points cross every frame)
            raise ValueError("Point3D needs a finite position and covariance")
        if not _symmetric_psd(cov):
            raise ValueError("Point3D covariance must be symmetric positive semi-definite")
        xyz, cov = xyz.copy(), cov.copy()
        xyz.flags.writeable = cov.flags.writeable = False  # values at the tool boundary are immutable
        object.__setattr__(self, "xyz", xyz)
        object.__setattr__(self, "cov", cov)
        if self.samples is not None:
            smp = np.array(self.samples, dtype=np.float32)
            if smp.ndim != 2 or smp.shape[1] != 3:
                raise ValueError(f"Point3D samples must be N x 3, got {smp.shape}")
            smp.flags.writeable = False
            object.__setattr__(self, "samples", smp)

    def __reduce__(self) -> tuple[Any, ...]:
        return (Point3D, (self.xyz, self.cov, self.n_points, self.method, dict(self.extras), self.samples))

    @property
    def x(self) -> float:
        return float(self.xyz[0])

    @property
    def y(self) -> float:
        return float(self.xyz[1])

    @property
    def z(self) -> float:
        return float(self.xyz[2])
