"""The trajectory cost C(θ; ξ) = θ_acc C_acc + θ_centripetal C_centripetal + θ_collision C_collision.

One function computes the sub-costs from positions, for generated candidates and for observed ground
truth alike, so that tuning compares like with like (docs/trajectory-generation.md, "Cost"):

- the trajectory is read every `COST_STEP_S` (0.5 s) from its current position on; velocity and
  acceleration are central differences there. At 10 Hz, second differences turn 3 cm of perception
  noise into about 7 m/s^2 of acceleration; at 2 Hz into 0.3 m/s^2;
- a is split into the tangential part a_t (along the velocity) and the normal part a_n = v^2 kappa
  (|v x a| / |v|); below 0.5 m/s the heading is noise, so a_n is taken as 0 and all of |a| counts as a_t;
- C_acc = sum a_t^2; C_centripetal = (1/Z1) sum (v^2 kappa)^2 with Z1 = 1 m^2/s^4, the unit of C_acc, so
  that θ_acc : θ_centripetal reads directly as the exchange rate between longitudinal and lateral
  acceleration;
- C_collision = (1/Z2) sum exp(-d_i^2) over the samples the ego's plan covers, d_i in metres from the
  ego's planned position at the same time, Z2 = 1: each sample spent on top of the plan costs as much
  as 1 m/s^2 of acceleration held for it. Without a plan it is 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

COST_STEP_S = 0.5
Z1_CENTRIPETAL = 1.0
Z2_COLLISION = 1.0
_MIN_HEADING_SPEED_MPS = 0.5
SUB_COSTS = ("acceleration", "centripetal", "collision")


@dataclass(frozen=True, slots=True)
class CostWeights:
    acceleration: float
    centripetal: float
    collision: float

    def as_array(self) -> np.ndarray:
        return np.array([self.acceleration, self.centripetal, self.collision], dtype=np.float64)

    @classmethod
    def from_array(cls, theta: np.ndarray) -> CostWeights:
        a, c, k = (float(v) for v in np.asarray(theta, dtype=np.float64))
        return cls(a, c, k)

    def as_dict(self) -> dict[str, float]:
        return {"acceleration": self.acceleration, "centripetal": self.centripetal, "collision": self.collision}


# Apollo's interaction-predictor defaults, and the uniform weights they are compared with.
APOLLO_DEFAULT = CostWeights(acceleration=0.2, centripetal=0.1, collision=1.0)
UNIFORM = CostWeights(1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0)


def cost_stride(step_s: float) -> int:
    stride = int(round(COST_STEP_S / step_s))
    if stride < 1 or abs(stride * step_s - COST_STEP_S) > 1e-9:
        raise ValueError(f"the trajectory step ({step_s} s) must divide {COST_STEP_S} s")
    return stride


@dataclass(slots=True)
class Kinematics:
    speed_mps: np.ndarray  # (..., K) at the interior cost samples
    tangential_mps2: np.ndarray  # a_t, signed along the velocity
    normal_mps2: np.ndarray  # a_n = v^2 kappa, left positive
    positions: np.ndarray  # (..., K + 2, 2) the cost samples


def kinematics(xy: np.ndarray, step_s: float) -> Kinematics:
    """Speed and acceleration of trajectories `xy` (..., T + 1, 2) every COST_STEP_S (central differences)."""
    stride = cost_stride(step_s)
    p = xy[..., ::stride, :]
    dt = COST_STEP_S
    v = (p[..., 2:, :] - p[..., :-2, :]) / (2.0 * dt)
    a = (p[..., 2:, :] - 2.0 * p[..., 1:-1, :] + p[..., :-2, :]) / (dt * dt)
    speed = np.hypot(v[..., 0], v[..., 1])
    moving = speed >= _MIN_HEADING_SPEED_MPS
    safe = np.maximum(speed, _MIN_HEADING_SPEED_MPS)
    a_n = np.where(moving, (v[..., 0] * a[..., 1] - v[..., 1] * a[..., 0]) / safe, 0.0)
    a_t = np.where(moving, (v[..., 0] * a[..., 0] + v[..., 1] * a[..., 1]) / safe, np.hypot(a[..., 0], a[..., 1]))
    return Kinematics(speed, a_t, a_n, p)


def sub_costs(xy: np.ndarray, step_s: float, ego_plan: np.ndarray | None = None) -> np.ndarray:
    """(..., 3) sub-costs of trajectories `xy` (..., T + 1, 2): the current position, then one point per
    `step_s`. `ego_plan` (T + 1, 2) holds the ego's planned positions at the same times (NaN where the
    plan does not reach), or (..., T + 1, 2) one per trajectory."""
    k = kinematics(xy, step_s)
    out = np.zeros((*xy.shape[:-2], 3))
    out[..., 0] = (k.tangential_mps2**2).sum(axis=-1)
    out[..., 1] = (k.normal_mps2**2).sum(axis=-1) / Z1_CENTRIPETAL
    if ego_plan is not None:
        plan = ego_plan[..., : xy.shape[-2], :][..., :: cost_stride(step_s), :]
        d2 = np.sum((k.positions - plan) ** 2, axis=-1)
        out[..., 2] = np.nansum(np.exp(-d2[..., 1:]), axis=-1) / Z2_COLLISION
    return out


def total_cost(sub: np.ndarray, weights: CostWeights | np.ndarray) -> np.ndarray:
    theta = weights.as_array() if isinstance(weights, CostWeights) else np.asarray(weights, dtype=np.float64)
    return sub @ theta
