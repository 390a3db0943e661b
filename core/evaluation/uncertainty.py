"""Probabilistic trajectory metrics: negative log-likelihood of the ground truth under each step's
bivariate Gaussian, and calibration — the share of ground-truth points inside the 1σ and 2σ ellipses,
which for a calibrated Gaussian is 1 - exp(-k²/2): 39.3 % and 86.5 %."""

from __future__ import annotations

import math

import numpy as np

EXPECTED_INSIDE = {"1sigma": 1 - math.exp(-0.5), "2sigma": 1 - math.exp(-2.0)}


def gaussian_metrics(points: np.ndarray, covariances: np.ndarray, truth: np.ndarray, valid: np.ndarray,
                     horizon_s: float, step_s: float) -> dict[str, float | int | None]:
    """Over every valid step up to `horizon_s` of every window with a full horizon (as ADE counts)."""
    steps = int(round(horizon_s / step_s))
    full = valid[:, :steps].all(axis=1) if truth.shape[1] >= steps else np.zeros(len(truth), bool)
    if not full.any() or points.shape[1] < steps:
        return {"horizon_s": horizon_s, "count": 0, "nll": None, "inside_1sigma": None, "inside_2sigma": None}
    d = (truth[full, :steps] - points[full, :steps])[..., None]  # (M, T, 2, 1)
    cov = covariances[full, :steps]
    # A tiny floor keeps degenerate covariances (a KF right after its first sample) invertible.
    cov = cov + np.eye(2) * 1e-9
    inv = np.linalg.inv(cov)
    m2 = (np.swapaxes(d, -1, -2) @ inv @ d)[..., 0, 0]
    logdet = np.log(np.linalg.det(cov))
    nll = 0.5 * m2 + 0.5 * logdet + math.log(2 * math.pi)
    return {"horizon_s": horizon_s, "count": int(full.sum()), "nll": float(nll.mean()),
            "inside_1sigma": float((m2 <= 1.0).mean()), "inside_2sigma": float((m2 <= 4.0).mean()),
            "expected_1sigma": EXPECTED_INSIDE["1sigma"], "expected_2sigma": EXPECTED_INSIDE["2sigma"]}
