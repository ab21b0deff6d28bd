"""Measured attribute calibration: per-condition confusion matrices and the correlation of repeated looks.

A perception's colour and type classifiers are measured on training seeds (`neusis perception
fit-confusion`, which writes `neusis-confusion/1` files such as tools/weights/carnet.confusion.json
beside the CarNet weights): for every weather/time-of-day condition a count matrix N[true,
predicted] of the classifier's top label on the cars it detected, and per attribute the
correlation rho of repeated observations of one car (`worldmodel.attributes`).

Smoothing (where counts are thin): the pooled matrix P (all conditions) is Laplace-smoothed,
P[c] = (N_all[c] + a) / (|N_all[c]| + a L); each condition is shrunk toward it with the strength of
k pseudo-observations per row,

    C_cond[c] = (N_cond[c] + k P[c]) / (|N_cond[c]| + k),

so a row with many looks is its own measurement and a row with few is the pooled one (a
hierarchical, empirical-Bayes estimate; the conditions are not factored into weather x light
effects because fog at dusk is not fog plus dusk: the shrinkage toward the pooled matrix is the
only sharing). A condition missing from the file gets P.

Fitting rho: the tempered posterior of `AttributeBelief` is evaluated, for every car of the
training flights (all its looks along the flight, at the mission's frame rate), at rho on a grid of
[0, 1]; rho is the value that maximises the summed log posterior of the true labels (the
`rho_grid` and `rho_log_lik` in the file). The intra-class correlation of the error indicator
1[prediction != truth] within cars (the ANOVA estimator, Kish's rho) is kept beside it as
`rho_icc`, a diagnostic.

The condition at run time: the scenario's weather and time of day. A UAV knows the time and senses
fog, rain and snow (visibility), so the world model is told the condition, not the truth of any car.

`attribute_models(...)` is the one factory that the agent and the evaluations use; it reads no
other part of the toolkit (the calibration files are found by path).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mission.io import file_sha256
from mission.vocabulary import CAR_COLORS, CAR_TYPES
from tools.toolkit import CARNET_WEIGHTS, WEIGHTS_DIR, calibration_beside

from .attributes import ConfusionModel, default_colour_model, default_type_model

FORMAT = "neusis-confusion/1"
ATTRIBUTES = ("colour", "type")
LABELS: dict[str, tuple[str, ...]] = {"colour": tuple(CAR_COLORS), "type": tuple(CAR_TYPES)}
#: The classifier tools an attribute comes from.
TOOLS = {"colour": "classify_object_attributes", "type": "classify_object_types"}

#: The measured calibration of each perception that has one, with its shipped weights (perception name -> file);
#: a run whose classifiers load other weights uses the file beside those (`RunConfig.calibration_files`).
CALIBRATIONS: dict[str, Path] = {"default": calibration_beside(WEIGHTS_DIR / CARNET_WEIGHTS)}
#: How a calibration file is made (named in the error for a missing or invalid one).
FIT_COMMAND = "neusis perception fit-confusion --seeds 1000..1003 --config CONFIG --out FILE"

Confusion = Literal["measured", "generic"]


class CalibrationError(ValueError):
    """A calibration file is missing, unreadable or not a neusis-confusion/1 file."""


# ----------------------------------------------------------------------------------------------- fitting

def smoothed_matrices(counts: Mapping[str, np.ndarray], pseudo: float = 1.0,
                      strength: float = 20.0) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The pooled matrix and each condition's matrix shrunk toward it (module docstring)."""
    if not counts:
        raise ValueError("no counts to fit")
    arrays = {c: np.asarray(m, dtype=np.float64) for c, m in counts.items()}
    total = sum(arrays.values())
    pooled = (total + pseudo) / (total + pseudo).sum(axis=1, keepdims=True)
    out = {}
    for cond, n in arrays.items():
        out[cond] = (n + strength * pooled) / (n.sum(axis=1, keepdims=True) + strength)
    return pooled, out


def tempered_log_posterior(log_lik_rows: np.ndarray, rho: float) -> np.ndarray:
    """log P(c | n observations) under a uniform prior, from their log-likelihood rows (n x L)."""
    rows = np.asarray(log_lik_rows, dtype=np.float64)
    n = len(rows)
    w = 1.0 / (1.0 + max(n - 1, 0) * rho)
    lp = w * rows.sum(axis=0)
    return lp - np.logaddexp.reduce(lp)


def fit_rho(clusters: Sequence[tuple[int, np.ndarray]], grid: Sequence[float] | None = None) -> tuple[float, list[float], list[float]]:
    """rho maximising sum over clusters of log P(true | its observations) (tempered), with the curve.

    A cluster is (index of the true label, n x L log-likelihoods of its n observations)."""
    g = [round(float(x), 3) for x in (np.linspace(0.0, 1.0, 51) if grid is None else grid)]
    ll = [float(sum(tempered_log_posterior(rows, r)[t] for t, rows in clusters)) for r in g]
    best = g[int(np.argmax(ll))] if clusters else 0.0
    return best, g, ll


def icc(groups: Sequence[Sequence[float]]) -> float | None:
    """One-way ANOVA intra-class correlation of a variable within groups (groups of one are left out)."""
    gs = [np.asarray(g, dtype=np.float64) for g in groups if len(g) >= 2]
    k = len(gs)
    n = sum(len(g) for g in gs)
    if k < 2 or n <= k:
        return None
    grand = np.concatenate(gs).mean()
    ssb = sum(len(g) * (g.mean() - grand) ** 2 for g in gs)
    ssw = sum(((g - g.mean()) ** 2).sum() for g in gs)
    msb, msw = ssb / (k - 1), ssw / (n - k)
    n0 = (n - sum(len(g) ** 2 for g in gs) / n) / (k - 1)
    den = msb + (n0 - 1) * msw
    return float(max(0.0, min(1.0, (msb - msw) / den))) if den > 0 else None


# ----------------------------------------------------------------------------------------------- the file

@dataclass(frozen=True)
class Calibration:
    """A loaded calibration file: per attribute, the pooled and per-condition matrices and rho."""

    path: Path
    perception: str
    backends: dict[str, str]
    pooled: dict[str, np.ndarray]
    conditions: dict[str, dict[str, np.ndarray]]
    rho: dict[str, float]
    weights_sha256: str | None = None

    def model(self, attribute: str, weather: str, time_of_day: str) -> ConfusionModel:
        """The attribute's measured model for the condition (the pooled matrix for one not measured)."""
        m = self.conditions[attribute].get(f"{weather}/{time_of_day}", self.pooled[attribute])
        return ConfusionModel(LABELS[attribute], m, rho=self.rho[attribute])


def _fail(path: Path, why: str) -> CalibrationError:
    return CalibrationError(f"{path}: {why}; make it with `{FIT_COMMAND.replace('FILE', str(path))}` "
                            f"(CONFIG: the configuration whose perception it measures)")


def _matrix(path: Path, where: str, value: Any, n: int) -> np.ndarray:
    m = np.asarray(value, dtype=np.float64)
    if m.shape != (n, n) or not np.isfinite(m).all() or (m < 0).any() or not np.allclose(m.sum(axis=1), 1, atol=1e-6):
        raise _fail(path, f"{where} is not a {n} x {n} matrix with rows summing to 1")
    return m


_CACHE: dict[tuple[Path, int, int], Calibration] = {}


def load_calibration(path: Path | str) -> Calibration:
    """Read and check a neusis-confusion/1 file (cached by path and modification time)."""
    path = Path(path)
    try:
        st = path.stat()
    except OSError:
        raise _fail(path, "no calibration file") from None
    key = (path.resolve(), st.st_mtime_ns, st.st_size)
    if key in _CACHE:
        return _CACHE[key]
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise _fail(path, f"cannot read the calibration ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise _fail(path, f"not a {FORMAT} file")
    try:
        attrs = data["attributes"]
        pooled, conditions, rho = {}, {}, {}
        for a in ATTRIBUTES:
            d = attrs[a]
            if tuple(d["labels"]) != LABELS[a]:
                raise _fail(path, f"{a} labels {d['labels']} are not {list(LABELS[a])}")
            n = len(LABELS[a])
            pooled[a] = _matrix(path, f"{a} pooled matrix", d["pooled"]["matrix"], n)
            conditions[a] = {c: _matrix(path, f"{a} matrix of {c}", v["matrix"], n)
                             for c, v in d["conditions"].items()}
            r = float(d["rho"])
            if not (math.isfinite(r) and 0 <= r <= 1):
                raise _fail(path, f"{a} rho {r} is not in [0, 1]")
            rho[a] = r
        cal = Calibration(path, str(data["perception"]), dict(data.get("backends", {})), pooled, conditions, rho,
                          (data.get("weights") or {}).get("sha256"))
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, CalibrationError):
            raise
        raise _fail(path, f"malformed calibration ({type(exc).__name__}: {exc})") from None
    weights = data.get("weights") or {}
    beside = path.parent / str(weights.get("file", ""))
    if weights.get("file") and weights.get("sha256") and beside.is_file() and file_sha256(beside) != weights["sha256"]:
        raise _fail(path, f"measured for other weights than {beside} (sha256 differs: retrained?)")
    _CACHE[key] = cal
    return cal


# ----------------------------------------------------------------------------------------------- the factory

def attribute_models(perception: str, weather: str, time_of_day: str, confusion: Confusion = "measured",
                     backends: Mapping[str, str] | None = None, colour_accuracy: float = 0.9,
                     type_accuracy: float = 0.9,
                     calibrations: Mapping[str, Path] | None = None) -> tuple[ConfusionModel, ConfusionModel]:
    """The colour and type models of the world model for a perception under a condition.

    `measured`: the perception's calibration file (`CALIBRATIONS`) for (weather, time_of_day), an
    attribute whose classifier backend (`backends`, the run's tool backends, when given) differs from
    the one measured falling back to the generic model; a perception without a calibration gets the
    generic models. `generic`: `default_colour_model(colour_accuracy)` and
    `default_type_model(type_accuracy)`, independent evidence (rho 0). A missing or invalid file for
    a measured perception raises CalibrationError naming the file and the command that makes it."""
    generic = (default_colour_model(colour_accuracy), default_type_model(type_accuracy))
    if confusion == "generic":
        return generic
    if confusion != "measured":
        raise ValueError(f"confusion must be 'measured' or 'generic', got {confusion!r}")
    path = (CALIBRATIONS if calibrations is None else calibrations).get(perception)
    if path is None:
        return generic
    cal = load_calibration(path)
    out = []
    for a, g in zip(ATTRIBUTES, generic):
        tool = TOOLS[a]
        same = backends is None or tool not in cal.backends or backends.get(tool) == cal.backends[tool]
        out.append(cal.model(a, weather, time_of_day) if same else g)
    return out[0], out[1]
