"""The Kalman filter family's tune hook: its process-noise density, chosen on held-in windows by the
evaluation's own ADE at the tune horizon (the measurement noise was estimated from the logs in train)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from core.evaluation.metrics import horizon_metrics
from core.models.base import TrainingData
from core.models.kalman import KalmanModel
from core.tuning.config import TuneConfig


def tune_process_noise(cfg: TuneConfig, step_s: float, kf: KalmanModel, data: TrainingData,
                       progress: Callable[[float, dict[str, Any]], None]) -> dict[str, Any]:
    steps = int(round(cfg.horizon_s / step_s))
    full = data.future_valid[:, :steps].all(axis=1)
    idx = np.flatnonzero(full)
    rng = np.random.default_rng(cfg.seed)
    if len(idx) > cfg.max_windows:
        idx = np.sort(rng.choice(idx, cfg.max_windows, replace=False))
    if len(idx) == 0:
        return {"skipped": f"no training window has a full {cfg.horizon_s} s future"}
    feats = {"history": {k: v[idx] for k, v in data.features["history"].items()}}
    grid = []
    for i, q in enumerate(cfg.kalman_process_noise_grid):
        kf.set_process_noise(q)
        pred = kf.predict(feats, steps).points
        m = horizon_metrics(pred, data.future_xy[idx], data.future_valid[idx], cfg.horizon_s, step_s)
        grid.append({"process_noise": q, "ade_m": m.ade_m, "fde_m": m.fde_m})
        progress((i + 1) / len(cfg.kalman_process_noise_grid), {"candidates_scored": i + 1})
    best = min(grid, key=lambda g: g["ade_m"])
    kf.set_process_noise(best["process_noise"])
    edges = (min(cfg.kalman_process_noise_grid), max(cfg.kalman_process_noise_grid))
    return {"parameter": "process_noise", "objective": f"ADE {cfg.horizon_s} s", "windows": int(len(idx)),
            "grid": grid, "chosen": best["process_noise"],
            # At an edge the optimum may lie outside the grid: widen it in the config.
            "at_grid_edge": best["process_noise"] in edges}
