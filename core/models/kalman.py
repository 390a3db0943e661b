"""Kalman-filter baseline: a constant-velocity KF filters the history, then propagates mean and
covariance over the horizon. Its noise is learned from the area's logs (fit + tune), not hand set."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from core.checks import number
from core.models.base import OutputKind, PredictionModel, TrainingData, TrajectoryPrediction


@dataclass(frozen=True, slots=True)
class KalmanConfig:
    step_s: float = 0.1
    process_noise: float = 0.01  # q: white-acceleration spectral density, m²/s³ (Apollo's default)
    measurement_noise: float = 0.25  # r: position variance, m² (Apollo's default)
    initial_velocity_variance: float = 0.1  # p, m²/s²

    def __post_init__(self) -> None:
        number("models.kalman", "step_s", self.step_s, 0.0, 1.0, open_lo=True)
        number("models.kalman", "process_noise", self.process_noise, 0.0, 1e6, open_lo=True)
        number("models.kalman", "measurement_noise", self.measurement_noise, 0.0, 1e6, open_lo=True)
        number("models.kalman", "initial_velocity_variance", self.initial_velocity_variance, 0.0, 1e6, open_lo=True)


def _matrices(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt
    # Discrete white-noise-acceleration model: the standard Q for a CV state [x, y, vx, vy].
    q1 = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    qm = np.zeros((4, 4))
    qm[np.ix_([0, 2], [0, 2])] = q1
    qm[np.ix_([1, 3], [1, 3])] = q1
    return f, qm


def kalman_filter_predict(
    history_xy: np.ndarray, history_valid: np.ndarray, velocity: np.ndarray, steps: int,
    dt: float, q: float, r: float, p0_v: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Batch KF over (N, H, 2) histories (invalid samples skipped), then `steps` predictions.

    Returns points (N, steps, 2) and position covariances (N, steps, 2, 2).
    """
    n, h, _ = history_xy.shape
    f, qm = _matrices(dt, q)
    hm = np.zeros((2, 4))
    hm[0, 0] = hm[1, 1] = 1.0
    rm = np.eye(2) * r
    first = np.argmax(history_valid, axis=1)
    x = np.zeros((n, 4))
    x[:, :2] = history_xy[np.arange(n), first]
    x[:, 2:] = velocity
    p = np.tile(np.diag([r, r, p0_v, p0_v]), (n, 1, 1))
    started = np.zeros(n, dtype=bool)
    for k in range(h):
        z, ok = history_xy[:, k], history_valid[:, k]
        # Predict only rows whose filter has started; before the first sample there is nothing to carry.
        xp = x @ f.T
        pp = f @ p @ f.T + qm
        x = np.where(started[:, None], xp, x)
        p = np.where(started[:, None, None], pp, p)
        upd = ok & started
        if upd.any():
            s = hm @ p[upd] @ hm.T + rm
            gain = p[upd] @ hm.T @ np.linalg.inv(s)
            innov = z[upd] - x[upd][:, :2]
            x[upd] = x[upd] + np.einsum("nij,nj->ni", gain, innov)
            p[upd] = (np.eye(4) - gain @ hm) @ p[upd]
        started |= ok
    pts = np.empty((n, steps, 2))
    covs = np.empty((n, steps, 2, 2))
    for k in range(steps):
        x = x @ f.T
        p = f @ p @ f.T + qm
        pts[:, k] = x[:, :2]
        covs[:, k] = p[:, :2, :2]
    return pts, covs


def estimate_measurement_noise(history_xy: np.ndarray, history_valid: np.ndarray) -> float:
    """Position noise variance from second differences: for CV motion with white noise σ²,
    var(x[k+1] - 2x[k] + x[k-1]) = 6σ² (acceleration inflates it, so this is an upper bound)."""
    ok = history_valid[:, 2:] & history_valid[:, 1:-1] & history_valid[:, :-2]
    d2 = history_xy[:, 2:] - 2 * history_xy[:, 1:-1] + history_xy[:, :-2]
    vals = d2[ok]
    if len(vals) < 10:
        return KalmanConfig.measurement_noise
    # Median absolute deviation resists the manoeuvres that would otherwise dominate the variance.
    mad = np.median(np.abs(vals - np.median(vals, axis=0)), axis=0)
    sigma2 = float(np.mean((1.4826 * mad) ** 2) / 6.0)
    return max(sigma2, 1e-4)


class KalmanModel(PredictionModel):
    name = "kalman"
    consumes = ("history",)
    output = OutputKind.TRAJECTORY
    Config = KalmanConfig

    def _q(self) -> float:
        return float(self.params.get("process_noise", self.config.process_noise))

    def _r(self) -> float:
        return float(self.params.get("measurement_noise", self.config.measurement_noise))

    def fit(self, data: TrainingData) -> dict[str, Any]:
        h = data.features["history"]
        r = estimate_measurement_noise(h["history_xy"], h["history_valid"])
        self.params["measurement_noise"] = r
        return {"samples": int(len(data.future_xy)), "measurement_noise": r}

    def set_process_noise(self, q: float) -> None:
        self.params["process_noise"] = float(q)

    def predict(self, features: dict[str, dict[str, np.ndarray]], steps: int) -> TrajectoryPrediction:
        h = features["history"]
        pts, covs = kalman_filter_predict(
            h["history_xy"], h["history_valid"], h["velocity"], steps,
            self.config.step_s, self._q(), self._r(), self.config.initial_velocity_variance,
        )
        return TrajectoryPrediction(points=pts, step_s=self.config.step_s, covariances=covs)
