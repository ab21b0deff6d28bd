"""Discrete attribute beliefs (colour, type) updated by Bayes' rule through a classifier confusion model.

The classifier's output s (a distribution over labels) is soft evidence: its likelihood under true
label c is L(c) = sum_k s_k C[c, k], where C[c, k] = P(classifier says k | true c).

Repeated looks at one object are not independent: the same car in the same light is mis-seen the
same way again (a white SUV in fog at dusk looks silver from every lane). The belief therefore keeps
the sum of the log-likelihoods and tempers it by the Kish design effect of its model's correlation
rho (`ConfusionModel.rho`, the correlation of repeated observations of one object under one
condition; 0 = independent):

    log P(c | s_1..s_n) = log prior(c) + (n_eff / n) * sum_i log L_i(c) - log Z,
    n_eff = n / (1 + (n - 1) * rho)

so n observations count as n_eff independent ones: rho = 0 gives the independent product
prior(c) * prod_i L_i(c); rho = 1 gives n identical observations the weight of one (the geometric
mean of the likelihoods); n_eff never exceeds 1 / rho, however often the object is seen. The
measured matrices and rho of a perception come from `worldmodel.calibration`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from mission.vocabulary import CAR_COLORS, CAR_TYPES, NEIGHBOUR_COLORS


@dataclass(frozen=True, eq=False)
class ConfusionModel:
    """C[true, predicted] over `labels` (rows sum to 1), and the correlation `rho` of repeated
    observations of one object (see the module docstring; 0 = independent evidence)."""

    labels: tuple[str, ...]
    matrix: np.ndarray
    rho: float = 0.0

    def __post_init__(self) -> None:
        n = len(self.labels)
        m = np.asarray(self.matrix, dtype=np.float64)
        if m.shape != (n, n) or (m < 0).any() or not np.allclose(m.sum(axis=1), 1.0, atol=1e-6):
            raise ValueError(f"a confusion matrix over {n} labels must be {n} x {n} with rows summing to 1")
        if not 0.0 <= float(self.rho) <= 1.0:
            raise ValueError(f"rho must be in [0, 1], got {self.rho}")
        object.__setattr__(self, "matrix", m)
        object.__setattr__(self, "rho", float(self.rho))

    def evidence_weight(self, n: int) -> float:
        """n_eff / n = 1 / (1 + (n - 1) rho): the weight of each of n observations of one object."""
        return 1.0 / (1.0 + max(n - 1, 0) * self.rho)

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
    """A posterior over one attribute's labels, and how many observations it holds.

    `log_post` given at construction is the (log) prior, uniform when omitted; `log_lik` is the sum of
    the observations' log-likelihoods, tempered by `model.evidence_weight(n)` (module docstring)."""

    model: ConfusionModel
    log_post: np.ndarray = field(default=None)  # type: ignore[assignment]
    n: int = 0
    log_lik: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        k = len(self.model.labels)
        if self.log_post is None:
            self.log_post = np.full(k, -np.log(k))
        self.log_post = np.asarray(self.log_post, dtype=np.float64)
        self._log_prior = self.log_post - np.logaddexp.reduce(self.log_post)
        if self.log_lik is None:
            self.log_lik = np.zeros(k)

    def update(self, scores: Mapping[str, float]) -> None:
        """Bayes' rule with one classifier output (tempered for correlated repeats)."""
        self.log_lik = self.log_lik + np.log(np.maximum(self.model.likelihood(scores), 1e-12))
        self.n += 1
        lp = self._log_prior + self.model.evidence_weight(self.n) * self.log_lik
        self.log_post = lp - np.logaddexp.reduce(lp)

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
