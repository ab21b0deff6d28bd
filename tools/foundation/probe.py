"""Linear probes: multinomial logistic regression on frozen image features (the paper's linear probing)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

PROBE_FORMAT = "neusis-probe/1"


class ProbeError(ValueError):
    """A probe file is missing, malformed, or does not fit the features it is applied to."""


@dataclass(frozen=True, eq=False)
class LinearProbe:
    """Logits = W @ ((f - mean) / std) + b over `labels`, for features f from one encoder."""

    labels: tuple[str, ...]
    weight: np.ndarray  # C x D
    bias: np.ndarray    # C
    mean: np.ndarray    # D
    std: np.ndarray     # D
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        c, d = len(self.labels), self.mean.shape[0] if self.mean.ndim == 1 else -1
        if c < 2 or len(set(self.labels)) != c:
            raise ProbeError(f"a probe needs at least two distinct labels, got {list(self.labels)}")
        if self.weight.shape != (c, d) or self.bias.shape != (c,) or self.std.shape != (d,):
            raise ProbeError(f"probe arrays do not agree: weight {self.weight.shape}, bias {self.bias.shape}, "
                             f"mean {self.mean.shape}, std {self.std.shape} for {c} labels")
        if not all(np.isfinite(a).all() for a in (self.weight, self.bias, self.mean, self.std)) or (self.std <= 0).any():
            raise ProbeError("probe arrays must be finite, with positive std")

    @property
    def dim(self) -> int:
        return int(self.mean.shape[0])

    def logits(self, features: np.ndarray) -> np.ndarray:
        """Logits (N x C) of features (N x D)."""
        f = np.atleast_2d(np.asarray(features, dtype=np.float64))
        if f.shape[1] != self.dim:
            raise ProbeError(f"probe expects {self.dim}-dimensional features, got {f.shape[1]} "
                             f"(was it fitted on another encoder? it says: {self.meta.get('encoder', 'unknown')})")
        return ((f - self.mean) / self.std) @ self.weight.T + self.bias

    def save(self, path: Path) -> None:
        """Write the probe as an .npz file (atomically)."""
        from mission.io import atomic_write

        arrays = {"labels": np.array(self.labels), "weight": self.weight, "bias": self.bias, "mean": self.mean,
                  "std": self.std, "meta": np.array(json.dumps({"format": PROBE_FORMAT, **self.meta}))}
        atomic_write(path, lambda fh: np.savez(fh, **arrays))

    @classmethod
    def load(cls, path: Path) -> "LinearProbe":
        """Read a probe written by `save`."""
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                if meta.get("format") != PROBE_FORMAT:
                    raise ProbeError(f"{path}: not a {PROBE_FORMAT} file (format {meta.get('format')!r})")
                return cls(tuple(str(v) for v in z["labels"]), z["weight"].astype(np.float64),
                           z["bias"].astype(np.float64), z["mean"].astype(np.float64), z["std"].astype(np.float64),
                           {k: v for k, v in meta.items() if k != "format"})
        except FileNotFoundError:
            raise ProbeError(f"probe file {path} does not exist") from None
        except (OSError, KeyError, ValueError) as exc:
            if isinstance(exc, ProbeError):
                raise
            raise ProbeError(f"{path}: cannot read probe ({exc})") from exc


def fit_linear_probe(features: np.ndarray, labels: list[str], classes: tuple[str, ...] | None = None,
                     l2: float = 1e-3, max_iter: int = 400, seed: int = 0, meta: dict[str, Any] | None = None
                     ) -> tuple[LinearProbe, float]:
    """Fit a probe (L-BFGS, L2 penalty) on standardised features; returns it and its training accuracy."""
    import torch
    import torch.nn.functional as F

    x = np.asarray(features, dtype=np.float32)
    if x.ndim != 2 or len(x) != len(labels) or len(x) == 0:
        raise ProbeError(f"need N x D features and N labels, got {x.shape} and {len(labels)}")
    classes = tuple(classes) if classes is not None else tuple(sorted(set(labels)))
    unknown = sorted(set(labels) - set(classes))
    if unknown:
        raise ProbeError(f"labels {unknown} are not among the classes {list(classes)}")
    mean, std = x.mean(axis=0), x.std(axis=0) + 1e-6
    torch.manual_seed(seed)
    xt = torch.from_numpy((x - mean) / std)
    yt = torch.tensor([classes.index(v) for v in labels], dtype=torch.int64)
    lin = torch.nn.Linear(x.shape[1], len(classes))
    opt = torch.optim.LBFGS(lin.parameters(), lr=0.5, max_iter=max_iter, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        opt.zero_grad()
        loss = F.cross_entropy(lin(xt), yt) + l2 * (lin.weight ** 2).sum()
        loss.backward()
        return loss

    opt.step(closure)
    with torch.no_grad():
        acc = float((lin(xt).argmax(1) == yt).float().mean())
    probe = LinearProbe(classes, lin.weight.detach().double().numpy(), lin.bias.detach().double().numpy(),
                        mean.astype(np.float64), std.astype(np.float64), dict(meta or {}))
    return probe, acc if math.isfinite(acc) else 0.0
