"""A Kalman filter over a (nearly) static 3D position, and the Mahalanobis gate used to associate observations."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Chi-square quantile for 3 degrees of freedom at 99 %: the association gate on d^2.
GATE_CHI2_3D_99 = 11.345


@dataclass
class PositionFilter:
    """State: a car's ENU position `x` (3) with covariance `P` (3 x 3); random-walk process noise
    `q` (m^2/s) allows for a slowly moving car and for model error."""

    x: np.ndarray
    P: np.ndarray
    t: float
    q: float = 0.01
    updates: int = 1

    @classmethod
    def start(cls, z: np.ndarray, R: np.ndarray, t: float, q: float = 0.01) -> "PositionFilter":
        return cls(np.array(z, dtype=np.float64), np.array(R, dtype=np.float64), t, q)

    def predict(self, t: float) -> None:
        """Advance to time t: the covariance grows by q * dt."""
        dt = max(0.0, t - self.t)
        self.P = self.P + self.q * dt * np.eye(3)
        self.t = max(self.t, t)

    def innovation(self, z: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual z - x and its covariance S = P + R."""
        return np.asarray(z, dtype=np.float64) - self.x, self.P + R

    def mahalanobis2(self, z: np.ndarray, R: np.ndarray) -> float:
        """Squared Mahalanobis distance of a measurement from the state."""
        y, S = self.innovation(z, R)
        return float(y @ np.linalg.solve(S, y))

    def update(self, z: np.ndarray, R: np.ndarray) -> None:
        """The Kalman update with a direct position measurement z of covariance R (Joseph form)."""
        y, S = self.innovation(z, R)
        K = np.linalg.solve(S.T, self.P.T).T  # P S^-1
        self.x = self.x + K @ y
        I_K = np.eye(3) - K
        self.P = I_K @ self.P @ I_K.T + K @ R @ K.T
        self.P = (self.P + self.P.T) / 2
        self.updates += 1
