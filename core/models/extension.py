"""Extension of a direct model's fixed-horizon trajectory (3 s) to the full horizon (8 s) under a
kinematic model, with its covariance propagated: constant velocity for pedestrians, constant turn rate
and velocity (CTRV) for vehicles. numpy only: the evaluation stage and the onboard runtime extend with
this one function, so the reported 8 s figures are what vehicles get.

The terminal state is read off the trajectory's last points: velocity from the last step, turn rate
from the heading change over the last `TURN_WINDOW` steps, clipped so that the lateral acceleration
stays within `MAX_LATERAL_ACCEL_MPS2` (a turn rate measured on a slow obstacle must not spin it).

Covariance: the last point's covariance (zero where the model gives none) plus, for every step τ
beyond it, the position variance of white-noise acceleration, q_a τ³ / 3 on both axes (q_a the
acceleration spectral density), and for CTRV the lateral variance of white-noise turn rate,
(v τ)² q_ω τ / 3 along the normal to the heading. Both grow without bound: the extension says it is
less sure the further it goes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TURN_WINDOW = 5
MAX_LATERAL_ACCEL_MPS2 = 4.0


@dataclass(frozen=True, slots=True)
class ExtensionConfig:
    accel_psd: float = 0.5  # q_a, m²/s³
    turn_rate_psd: float = 0.01  # q_ω, rad²/s³


def extend(points: np.ndarray, covariances: np.ndarray | None, step_s: float, steps: int, kinematics: np.ndarray,
           config: ExtensionConfig = ExtensionConfig(), with_covariances: bool = True
           ) -> tuple[np.ndarray, np.ndarray | None]:
    """Points (N, T, 2) and covariances (N, T, 2, 2) or None → (N, steps, 2) and (N, steps, 2, 2).
    `kinematics` (N,) bool: True for CTRV (vehicles), False for constant velocity (pedestrians).
    Rows whose points are NaN stay NaN. `with_covariances=False`: the points only (None for the
    covariances), for callers that read none: the same points, at about half the cost."""
    n, t, _ = points.shape
    cov = np.zeros((n, t, 2, 2)) if covariances is None and with_covariances else covariances
    if steps <= t:
        return points[:, :steps], None if cov is None else cov[:, :steps]
    if t < 2:
        raise ValueError("a trajectory needs two points to be extended")
    extra = steps - t
    velocity = (points[:, -1] - points[:, -2]) / step_s
    speed = np.hypot(velocity[:, 0], velocity[:, 1])
    heading = np.arctan2(velocity[:, 1], velocity[:, 0])
    w = min(TURN_WINDOW, t - 1)
    d = np.diff(points[:, -(w + 1):], axis=1)
    step_heading = np.unwrap(np.arctan2(d[..., 1], d[..., 0]), axis=1)
    turn = np.where(w > 1, (step_heading[:, -1] - step_heading[:, 0]) / (max(w - 1, 1) * step_s), 0.0)
    # Too short a step to have a heading (standing still): no turn.
    moving = np.all(np.hypot(d[..., 0], d[..., 1]) > 1e-3, axis=1)
    limit = MAX_LATERAL_ACCEL_MPS2 / np.maximum(speed, 1e-6)
    turn = np.where(np.asarray(kinematics, bool) & moving, np.clip(turn, -limit, limit), 0.0)
    # The last chord's direction is the heading half a step back; the tangent at the last point is
    # half a step's turn further.
    heading = heading + 0.5 * turn * step_s
    tau = np.arange(1, extra + 1) * step_s  # (E,)
    ang = heading[:, None] + turn[:, None] * tau[None, :]
    small = np.abs(turn) < 1e-6
    # Exact CTRV positions (the arc), and the straight line where the turn rate is ~0.
    safe = np.where(small, 1.0, turn)
    dx = np.where(small[:, None], speed[:, None] * tau[None] * np.cos(heading)[:, None],
                  speed[:, None] / safe[:, None] * (np.sin(ang) - np.sin(heading)[:, None]))
    dy = np.where(small[:, None], speed[:, None] * tau[None] * np.sin(heading)[:, None],
                  speed[:, None] / safe[:, None] * (np.cos(heading)[:, None] - np.cos(ang)))
    tail = points[:, -1][:, None, :] + np.stack([dx, dy], axis=-1)
    if not with_covariances:
        return np.concatenate([points, tail], axis=1), None
    accel_var = config.accel_psd * tau**3 / 3.0  # (E,)
    lateral_var = np.where(np.asarray(kinematics, bool)[:, None],
                           (speed[:, None] * tau[None]) ** 2 * config.turn_rate_psd * tau[None] / 3.0, 0.0)
    normal = np.stack([-np.sin(ang), np.cos(ang)], axis=-1)  # (N, E, 2)
    tail_cov = (cov[:, -1][:, None] + accel_var[None, :, None, None] * np.eye(2)
                + lateral_var[..., None, None] * normal[..., :, None] * normal[..., None, :])
    return np.concatenate([points, tail], axis=1), np.concatenate([cov, tail_cov], axis=1)
