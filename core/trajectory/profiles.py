"""Temporal profiles along a reference path, in its Frenet frame (s along the path, l to its left).

Longitudinal: quartic s(t) from (0, v0, a0) to speed v_T with zero acceleration at the end time T,
then v_T held (quartic, because the end position is free). A profile whose speed would turn negative
stops and stays stopped: a car brakes to a standstill, it does not reverse. Lateral: quintic l(t) from
(l0, dl0, 0) to the centre line (0, 0, 0) at T_lat, then 0. All profiles of an obstacle come out of
one array expression; the grid is GenerationConfig's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.trajectory.config import GenerationConfig


@dataclass(slots=True)
class Longitudinal:
    s: np.ndarray  # (L, T + 1) arclength from the current position, t = 0, dt, ..., horizon
    end_time_s: np.ndarray  # (L,)
    end_speed_mps: np.ndarray  # (L,)
    feasible: np.ndarray  # (L,) bool


def times(cfg: GenerationConfig) -> np.ndarray:
    return np.arange(cfg.steps + 1) * cfg.step_s


def longitudinal(v0: float, a0: float, cfg: GenerationConfig, max_speed_mps: float | None = None) -> Longitudinal:
    vmax = cfg.max_speed_mps if max_speed_mps is None else min(max_speed_mps, cfg.max_speed_mps)
    end_t, accel = np.meshgrid(np.asarray(cfg.end_times_s, float), np.asarray(cfg.mean_accels_mps2, float),
                               indexing="ij")
    end_t, accel = end_t.ravel(), accel.ravel()
    v_end = np.clip(v0 + accel * end_t, 0.0, max(vmax, v0))
    big_t = end_t[:, None]
    # s = v0 t + a0 t^2 / 2 + c3 t^3 + c4 t^4 with s'(T) = v_T and s''(T) = 0.
    rhs_v = v_end - v0 - a0 * end_t
    rhs_a = -a0
    c4 = (end_t * rhs_a / 2.0 - rhs_v) / (2.0 * end_t**3)
    c3 = (rhs_a - 12.0 * c4 * end_t**2) / (6.0 * end_t)
    t = times(cfg)[None, :]
    tc = np.minimum(t, big_t)
    c3, c4 = c3[:, None], c4[:, None]
    s_poly = v0 * tc + 0.5 * a0 * tc**2 + c3 * tc**3 + c4 * tc**4
    v_poly = v0 + a0 * tc + 3.0 * c3 * tc**2 + 4.0 * c4 * tc**3
    a_poly = a0 + 6.0 * c3 * tc + 12.0 * c4 * tc**2
    jerk = 6.0 * c3 + 24.0 * c4 * tc
    inside = t <= big_t
    s = s_poly + np.where(inside, 0.0, v_end[:, None] * (t - big_t))
    v = np.where(inside, v_poly, v_end[:, None])
    a = np.where(inside, a_poly, 0.0)
    # Where the speed would turn negative, hold the position reached: stopped, not reversing.
    stopped = np.logical_or.accumulate(v < 0.0, axis=1)
    s = np.where(stopped, np.maximum.accumulate(np.where(stopped, -np.inf, s), axis=1), s)
    a = np.where(stopped, 0.0, a)
    jerk = np.where(inside & ~stopped, jerk, 0.0)
    excess = (
        np.maximum(np.max(v, axis=1) - vmax, 0.0)
        + np.maximum(np.max(a, axis=1) - cfg.max_accel_mps2, 0.0)
        + np.maximum(-np.min(a, axis=1) - cfg.max_decel_mps2, 0.0)
        + np.maximum(np.max(np.abs(jerk), axis=1) - cfg.max_jerk_mps3, 0.0)
    )
    feasible = excess <= 1e-9
    if not feasible.any():
        # A state outside the limits (a measured hard brake) still needs a prediction: keep the profile
        # that breaks them least.
        feasible[int(np.argmin(excess))] = True
    return Longitudinal(s, end_t, v_end, feasible)


def lateral(l0: np.ndarray, dl0: np.ndarray, cfg: GenerationConfig) -> np.ndarray:
    """(P, K, T + 1) offsets for P paths (current offsets l0, lateral speeds dl0) and K settle times."""
    big_t = np.asarray(cfg.lateral_times_s, float)
    # l = l0 + dl0 t + c3 t^3 + c4 t^4 + c5 t^5 with l(T) = l'(T) = l''(T) = 0 (and l''(0) = 0).
    m = np.stack([
        np.stack([big_t**3, big_t**4, big_t**5], -1),
        np.stack([3 * big_t**2, 4 * big_t**3, 5 * big_t**4], -1),
        np.stack([6 * big_t, 12 * big_t**2, 20 * big_t**3], -1),
    ], axis=1)  # (K, 3, 3)
    l0, dl0 = np.asarray(l0, float)[:, None], np.asarray(dl0, float)[:, None]
    rhs = np.stack([-(l0 + dl0 * big_t), -np.broadcast_to(dl0, (len(l0), len(big_t))),
                    np.zeros((len(l0), len(big_t)))], axis=-1)  # (P, K, 3)
    coef = np.einsum("kij,pkj->pki", np.linalg.inv(m), rhs)
    t = times(cfg)[None, None, :]
    tc = np.minimum(t, big_t[None, :, None])
    out = l0[:, :, None] + dl0[:, :, None] * tc + sum(coef[..., i, None] * tc ** (i + 3) for i in range(3))
    return np.where(t <= big_t[None, :, None], out, 0.0)
