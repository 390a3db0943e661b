"""Temporal profiles along a reference path, in its Frenet frame (s along the path, l to its left).

Longitudinal: quartic s(t) from (0, v0, a0) to speed v_T with zero acceleration at the end time T,
then v_T held (quartic, because the end position is free). A profile whose speed would turn negative
stands still instead: a car brakes to a standstill, it does not reverse. Lateral: quintic l(s) from
(l0, slope, 0) to the centre line (0, 0, 0) over a settle distance, as a function of the distance
travelled (see `lateral`). All profiles of an obstacle come out of one array expression; the grid is
GenerationConfig's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.trajectory.config import GenerationConfig


@dataclass(slots=True)
class Longitudinal:
    s: np.ndarray  # (L, T + 1) arclength from the current position, t = 0, dt, ..., horizon; (N, L, T + 1) batched
    end_time_s: np.ndarray  # (L,)
    end_speed_mps: np.ndarray  # (L,); (N, L) batched
    feasible: np.ndarray  # (L,) bool; (N, L) batched


def times(cfg: GenerationConfig) -> np.ndarray:
    return np.arange(cfg.steps + 1) * cfg.step_s


def longitudinal(v0: float, a0: float, cfg: GenerationConfig) -> Longitudinal:
    """The L profiles of one obstacle."""
    b = longitudinal_batch(np.array([v0], float), np.array([a0], float), cfg)
    return Longitudinal(b.s[0], b.end_time_s, b.end_speed_mps[0], b.feasible[0])


def longitudinal_batch(v0: np.ndarray, a0: np.ndarray, cfg: GenerationConfig) -> Longitudinal:
    """The L profiles of each of N obstacles (speeds v0, accelerations a0 (N,)), element for element
    what `longitudinal` gives each alone."""
    vmax = cfg.max_speed_mps
    end_t, accel = np.meshgrid(np.asarray(cfg.end_times_s, float), np.asarray(cfg.mean_accels_mps2, float),
                               indexing="ij")
    end_t, accel = end_t.ravel(), accel.ravel()
    n, n_l = len(v0), len(end_t)
    v0c, a0c = np.asarray(v0, float)[:, None], np.asarray(a0, float)[:, None]  # (N, 1)
    v_end = np.clip(v0c + accel * end_t, 0.0, np.maximum(vmax, v0c))  # (N, L)
    big_t = end_t[:, None]
    # s = v0 t + a0 t^2 / 2 + c3 t^3 + c4 t^4 with s'(T) = v_T and s''(T) = 0.
    rhs_v = v_end - v0c - a0c * end_t
    rhs_a = -a0c
    c4 = (end_t * rhs_a / 2.0 - rhs_v) / (2.0 * end_t**3)
    c3 = (rhs_a - 12.0 * c4 * end_t**2) / (6.0 * end_t)
    t = times(cfg)[None, :]
    tc = np.minimum(t, big_t)  # (L, T + 1)
    c3, c4 = c3[..., None], c4[..., None]  # (N, L, 1)
    v0t, a0t = v0c[..., None], a0c[..., None]  # (N, 1, 1)
    s_poly = v0t * tc + 0.5 * a0t * tc**2 + c3 * tc**3 + c4 * tc**4
    v_poly = v0t + a0t * tc + 3.0 * c3 * tc**2 + 4.0 * c4 * tc**3
    a_poly = a0t + 6.0 * c3 * tc + 12.0 * c4 * tc**2
    jerk = 6.0 * c3 + 24.0 * c4 * tc
    inside = np.broadcast_to(t <= big_t, (n, n_l, t.shape[1]))
    s = s_poly + np.where(inside, 0.0, v_end[..., None] * (t - big_t))
    v = np.where(inside, v_poly, v_end[..., None])
    a = np.where(inside, a_poly, 0.0)
    # Where the speed would turn negative the car stands instead of reversing; a profile whose end speed
    # is positive (a measured deceleration of a car about to move off) starts again once the
    # polynomial's speed turns positive. Such rows are integrated from the clamped speed.
    dips = (v < 0.0).any(axis=-1)
    if dips.any():
        vc = np.maximum(v[dips], 0.0)
        dt = cfg.step_s
        s[dips] = np.concatenate([np.zeros((int(dips.sum()), 1)),
                                  np.cumsum(0.5 * (vc[:, 1:] + vc[:, :-1]) * dt, axis=1)], axis=1)
        standing = v[dips] < 0.0
        a[dips] = np.where(standing, 0.0, a[dips])
        jerk[dips] = np.where(standing, 0.0, jerk[dips])
        v[dips] = vc
    jerk = np.where(inside, jerk, 0.0)
    excess = (
        np.maximum(np.max(v, axis=-1) - vmax, 0.0)
        + np.maximum(np.max(a, axis=-1) - cfg.max_accel_mps2, 0.0)
        + np.maximum(-np.min(a, axis=-1) - cfg.max_decel_mps2, 0.0)
        + np.maximum(np.max(np.abs(jerk), axis=-1) - cfg.max_jerk_mps3, 0.0)
    )
    feasible = excess <= 1e-9
    none = np.flatnonzero(~feasible.any(axis=1))
    # A state outside the limits (a measured hard brake) still needs a prediction: keep the profile
    # that breaks them least.
    feasible[none, np.argmin(excess[none], axis=1)] = True
    return Longitudinal(s, end_t, v_end, feasible)


# Settle distances are v0 * T_lat, but at least this speed times T_lat: a slow car still needs some
# road to move across, and a stopped one does not move across at all (s stays 0).
_MIN_SETTLE_SPEED_MPS = 2.0
# l(u) = l0 + m0 u + c3 u^3 + c4 u^4 + c5 u^5 on u = s / D in [0, 1] with l(1) = l'(1) = l''(1) = 0 and
# l''(0) = 0; the same 3 x 3 system for every settle distance once s is normalised.
_SETTLE = np.linalg.inv(np.array([[1.0, 1.0, 1.0], [3.0, 4.0, 5.0], [6.0, 12.0, 20.0]]))


def lateral(l0: np.ndarray, slope0: np.ndarray, s: np.ndarray, v0: float | np.ndarray,
            cfg: GenerationConfig) -> np.ndarray:
    """(P, L, K, T + 1) lateral offsets for P paths (current offsets l0, dl/ds slopes slope0), along
    the L longitudinal profiles `s` (L, T + 1), for K lateral profiles: settle on the centre line
    within v0 * T_lat of road for each of cfg.lateral_times_s, plus, with cfg.lateral_hold, keep the
    current offset (drivers off the centre line of a mapped lane mostly stay there). Batched over
    obstacles, `s` is (P, L, T + 1) and `v0` (P,): each path with its own obstacle's profiles.

    Lateral motion is a function of the distance travelled, not of time, so a car that stops stops
    moving across too."""
    l0 = np.asarray(l0, float)
    m_slope = np.clip(np.asarray(slope0, float), -1.0, 1.0)
    s = np.broadcast_to(s, (len(l0), *s.shape[-2:]))  # (P, L, T + 1)
    speed = np.broadcast_to(np.maximum(np.asarray(v0, float), _MIN_SETTLE_SPEED_MPS), (len(l0),))
    dist = speed[:, None] * np.asarray(cfg.lateral_times_s, float)[None, :]  # (P, K)
    m0 = m_slope[:, None] * dist  # (P, K) the slope in u units
    rhs = np.stack([-(l0[:, None] + m0), -m0, np.zeros_like(m0)], axis=-1)  # (P, K, 3)
    coef = rhs @ _SETTLE.T  # (P, K, 3)
    u = np.minimum(s[:, None, :, :] / dist[:, :, None, None], 1.0)  # (P, K, L, T + 1)
    u = u.transpose(0, 2, 1, 3)  # (P, L, K, T + 1)
    c = coef[:, None, :, :, None]  # (P, 1, K, 3, 1)
    out = l0[:, None, None, None] + m0[:, None, :, None] * u + c[..., 0, :] * u**3 + c[..., 1, :] * u**4 \
        + c[..., 2, :] * u**5
    if cfg.lateral_hold:
        hold = np.broadcast_to(l0[:, None, None, None], (len(l0), s.shape[1], 1, s.shape[2]))
        out = np.concatenate([out, hold], axis=2)
    return out
