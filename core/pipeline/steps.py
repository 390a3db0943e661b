"""Train, tune and evaluate on feature tables. Pure functions: the workers load tables from the
feature store, call these, and store what comes back."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from core.errors import ConfigError
from core.evaluation.metrics import evaluate_predictions, horizon_metrics, select_windows
from core.features.table import FeatureTable
from core.models.base import PredictionModel, TrainingData
from core.models.kalman import KalmanModel
from core.models.registry import model_class
from core.pipeline.config import JobConfig

Progress = Callable[[float, dict[str, Any]], None]


def _noop(_f: float, _c: dict[str, Any]) -> None:
    return None


def windows_for(
    histories: list[FeatureTable], labels: list[FeatureTable], cfg: JobConfig
) -> tuple[TrainingData, dict[str, np.ndarray]]:
    """Evaluation windows of several logs stacked into one TrainingData (+ the key columns)."""
    feats: dict[str, list[np.ndarray]] = {}
    fut, val, keys_log, keys_obs, keys_ts = [], [], [], [], []
    for hist, lab in zip(histories, labels, strict=True):
        rows = select_windows(hist.timestamps_ns, hist.obstacle_ids, hist.columns["history_valid"], cfg.evaluation)
        h = hist.take(rows)
        lab_rows = lab.align_to(h)
        for name, col in h.columns.items():
            feats.setdefault(name, []).append(col)
        fut.append(lab.columns["future_xy"][lab_rows])
        val.append(lab.columns["future_valid"][lab_rows])
        keys_log.append(np.full(len(h), hist.road_test_id))
        keys_obs.append(h.obstacle_ids)
        keys_ts.append(h.timestamps_ns)
    if not fut:
        raise ConfigError("no logs to build windows from")
    features = {"history": {k: np.concatenate(v) for k, v in feats.items()}}
    data = TrainingData(features, np.concatenate(fut).astype(np.float64), np.concatenate(val), cfg.annotate.step_s)
    keys = {"road_test_id": np.concatenate(keys_log), "obstacle_id": np.concatenate(keys_obs),
            "timestamp_ns": np.concatenate(keys_ts)}
    return data, keys


def build_models(cfg: JobConfig) -> dict[str, PredictionModel]:
    return {name: model_class(name).from_overrides(cfg.model_overrides.get(name)) for name in cfg.models}


def fit_models(cfg: JobConfig, data: TrainingData, progress: Progress = _noop) -> tuple[dict[str, PredictionModel],
                                                                                        dict[str, Any]]:
    models = build_models(cfg)
    stats: dict[str, Any] = {}
    for i, (name, model) in enumerate(models.items()):
        stats[name] = model.fit(data)
        progress((i + 1) / len(models), {"models_trained": i + 1, "samples": int(len(data.future_xy))})
    return models, stats


def tune_models(
    cfg: JobConfig, models: dict[str, PredictionModel], data: TrainingData, progress: Progress = _noop
) -> dict[str, Any]:
    """Tune what each model exposes for tuning on held-in data; returns what was chosen and why."""
    report: dict[str, Any] = {}
    kf = models.get(KalmanModel.name)
    if kf is None:
        return report
    steps = int(round(cfg.tune.horizon_s / cfg.annotate.step_s))
    full = data.future_valid[:, :steps].all(axis=1)
    idx = np.flatnonzero(full)
    rng = np.random.default_rng(cfg.tune.seed)
    if len(idx) > cfg.tune.max_windows:
        idx = np.sort(rng.choice(idx, cfg.tune.max_windows, replace=False))
    if len(idx) == 0:
        return {KalmanModel.name: {"skipped": f"no training window has a full {cfg.tune.horizon_s} s future"}}
    feats = {"history": {k: v[idx] for k, v in data.features["history"].items()}}
    grid = []
    for i, q in enumerate(cfg.tune.kalman_process_noise_grid):
        kf.set_process_noise(q)
        pred = kf.predict(feats, steps).points
        m = horizon_metrics(pred, data.future_xy[idx], data.future_valid[idx], cfg.tune.horizon_s,
                            cfg.annotate.step_s)
        grid.append({"process_noise": q, "ade_m": m.ade_m, "fde_m": m.fde_m})
        progress((i + 1) / len(cfg.tune.kalman_process_noise_grid), {"candidates_scored": i + 1})
    best = min(grid, key=lambda g: g["ade_m"])
    kf.set_process_noise(best["process_noise"])
    edges = (min(cfg.tune.kalman_process_noise_grid), max(cfg.tune.kalman_process_noise_grid))
    report[KalmanModel.name] = {"parameter": "process_noise", "objective": f"ADE {cfg.tune.horizon_s} s",
                                "windows": int(len(idx)), "grid": grid, "chosen": best["process_noise"],
                                # At an edge the optimum may lie outside the grid: widen it in the config.
                                "at_grid_edge": best["process_noise"] in edges}
    return report


def evaluate_models(
    cfg: JobConfig, models: dict[str, PredictionModel], data: TrainingData, progress: Progress = _noop
) -> dict[str, Any]:
    steps = int(round(max(cfg.evaluation.horizons_s) / cfg.annotate.step_s))
    steps = min(steps, data.future_xy.shape[1])
    types = data.features["history"]["type"]
    current = data.features["history"]["history_xy"][:, -1]
    results: dict[str, Any] = {}
    for i, (name, model) in enumerate(models.items()):
        pred = model.predict(data.features, steps).points
        results[name] = evaluate_predictions(pred, data.future_xy, data.future_valid, types, current,
                                             cfg.evaluation).as_dict()
        progress((i + 1) / len(models), {"models_evaluated": i + 1, "windows": int(len(pred))})
    return results
