"""Discrete attribute beliefs (colour, type) updated by Bayes' rule through a classifier confusion model.

The classifier's output s (a distribution over labels) is soft evidence: its likelihood under true
label c is L(c) = sum_k s_k C[c, k], where C[c, k] = P(classifier says k | true c). The posterior is
prior(c) * prod_i L_i(c), normalised: evidence multiplies, it is not averaged.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from mission.vocabulary import CAR_COLORS, CAR_TYPES, NEIGHBOUR_COLORS


@dataclass(frozen=True, eq=False)
class ConfusionModel:
    """C[true, predicted] over `labels` (rows sum to 1)."""

    labels: tuple[str, ...]
    matrix: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.labels)
        m = np.asarray(self.matrix, dtype=np.float64)
        if m.shape != (n, n) or (m < 0).any() or not np.allclose(m.sum(axis=1), 1.0, atol=1e-6):
            raise ValueError(f"a confusion matrix over {n} labels must be {n} x {n} with rows summing to 1")
        object.__setattr__(self, "matrix", m)

    @classmethod
    def from_accuracy(cls, labels: Sequence[str], accuracy: float,
                      neighbours: Mapping[str, Sequence[str]] | None = None, neighbour_share: float = 0.7) -> "ConfusionModel":
        """Correct with probability `accuracy`; errors go mostly (`neighbour_share`) to the label's
        neighbours (e.g. red <-> orange), the rest evenly to the others."""
        if not 0 < accuracy < 1:
            raise ValueError(f"accuracy must be in (0, 1), got {accuracy}")
        labels = tuple(labels)
        n = len(labels)
        m = np.zeros((n, n))
        for i, lab in enumerate(labels):
            near = [labels.index(x) for x in (neighbours or {}).get(lab, ()) if x in labels]
            far = [j for j in range(n) if j != i and j not in near]
            err = 1 - accuracy
            share = neighbour_share if near and far else (1.0 if near else 0.0)
            for j in near:
                m[i, j] = err * share / len(near)
            for j in far:
                m[i, j] = err * (1 - share) / len(far)
            m[i, i] = accuracy
        return cls(labels, m)

    @classmethod
    def from_counts(cls, labels: Sequence[str], counts: np.ndarray, pseudo: float = 1.0) -> "ConfusionModel":
        """From a confusion count matrix (rows true, columns predicted), with Laplace smoothing."""
        c = np.asarray(counts, dtype=np.float64) + pseudo
        return cls(tuple(labels), c / c.sum(axis=1, keepdims=True))

    def likelihood(self, scores: Mapping[str, float]) -> np.ndarray:
        """L(c) for every true label c, given the classifier's scores (labels outside the model ignored)."""
        s = np.array([float(scores.get(lab, 0.0)) for lab in self.labels])
        if s.sum() <= 0:
            return np.ones(len(self.labels))
        s = s / s.sum()
        return self.matrix @ s


def default_colour_model(accuracy: float = 0.9) -> ConfusionModel:
    return ConfusionModel.from_accuracy(CAR_COLORS, accuracy, NEIGHBOUR_COLORS)


def default_type_model(accuracy: float = 0.9) -> ConfusionModel:
    return ConfusionModel.from_accuracy(CAR_TYPES, accuracy)


@dataclass
class AttributeBelief:
    """A posterior over one attribute's labels (uniform prior), and how many observations it holds."""

    model: ConfusionModel
    log_post: np.ndarray = field(default=None)  # type: ignore[assignment]
    n: int = 0

    def __post_init__(self) -> None:
        if self.log_post is None:
            self.log_post = np.full(len(self.model.labels), -np.log(len(self.model.labels)))

    def update(self, scores: Mapping[str, float]) -> None:
        """Bayes' rule with one classifier output."""
        self.log_post = self.log_post + np.log(np.maximum(self.model.likelihood(scores), 1e-12))
        self.log_post -= np.logaddexp.reduce(self.log_post)
        self.n += 1

    @property
    def probs(self) -> dict[str, float]:
        p = np.exp(self.log_post - self.log_post.max())
        p /= p.sum()
        return {lab: float(v) for lab, v in zip(self.model.labels, p)}

    def best(self) -> tuple[str, float]:
        p = self.probs
        lab = max(p, key=p.__getitem__)
        return lab, p[lab]


@dataclass
class MeanScores:
    """The naive-accumulation ablation: the running mean of the classifier's scores."""

    labels: tuple[str, ...]
    total: np.ndarray = field(default=None)  # type: ignore[assignment]
    n: int = 0

    def __post_init__(self) -> None:
        if self.total is None:
            self.total = np.zeros(len(self.labels))

    def update(self, scores: Mapping[str, float]) -> None:
        s = np.array([float(scores.get(lab, 0.0)) for lab in self.labels])
        if s.sum() > 0:
            self.total = self.total + s / s.sum()
            self.n += 1

    @property
    def probs(self) -> dict[str, float]:
        if self.n == 0:
            return {lab: 1.0 / len(self.labels) for lab in self.labels}
        return {lab: float(v / self.n) for lab, v in zip(self.labels, self.total)}
