"""Train, tune and evaluate on feature tables. Pure functions: the workers load tables from the
feature store, call these, and store what comes back."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from core.errors import ConfigError
from core.evaluation.metrics import evaluate_predictions, select_windows
from core.evaluation.uncertainty import gaussian_metrics
from core.features.table import FeatureTable
from core.labels.annotate import MAP_SUB_KEYS
from core.models.base import OutputKind, PredictionModel, TrainingData
from core.models.registry import family, model_class
from core.pipeline.config import JobConfig

Progress = Callable[[float, dict[str, Any]], None]


def _noop(_f: float, _c: dict[str, Any]) -> None:
    return None


def windows_for(
    histories: list[FeatureTable], labels: list[FeatureTable], cfg: JobConfig,
    extra: dict[str, list[FeatureTable]] | None = None, scenes: list[FeatureTable] | None = None,
    training: bool = False,
) -> tuple[TrainingData, dict[str, np.ndarray]]:
    """Windows of several logs stacked into one TrainingData (+ the key columns).

    Evaluation windows follow the documented protocol (cfg.evaluation: one per obstacle per second);
    training windows are denser (cfg.training). `extra` sub-keys (junction, lane_sequence, pedestrian)
    are joined onto the rows by key, and the `scene` label columns go into TrainingData.labels."""
    extra = extra or {}
    sel = cfg.training if training else cfg.evaluation
    select_cfg = dataclasses.replace(cfg.evaluation, stride_steps=sel.stride_steps,
                                     min_history_points=sel.min_history_points)
    feats: dict[str, dict[str, list[np.ndarray]]] = {}
    scene_cols: dict[str, list[np.ndarray]] = {}
    fut, val, keys_log, keys_obs, keys_ts, log_index, frame_rows = [], [], [], [], [], [], []
    for i, (hist, lab) in enumerate(zip(histories, labels, strict=True)):
        rows = select_windows(hist.timestamps_ns, hist.obstacle_ids, hist.columns["history_valid"], select_cfg)
        h = hist.take(rows)
        parts = {"history": h, **{sub: tables[i].take(tables[i].align_to(h)) for sub, tables in extra.items()}}
        for sub, table in parts.items():
            for name, col in table.columns.items():
                feats.setdefault(sub, {}).setdefault(name, []).append(col)
        if scenes is not None:
            sc = scenes[i].take(scenes[i].align_to(h))
            for name, col in sc.columns.items():
                scene_cols.setdefault(name, []).append(col)
        lab_rows = lab.align_to(h)
        fut.append(lab.columns["future_xy"][lab_rows])
        val.append(lab.columns["future_valid"][lab_rows])
        keys_log.append(np.full(len(h), hist.road_test_id))
        keys_obs.append(h.obstacle_ids)
        keys_ts.append(h.timestamps_ns)
        log_index.append(np.full(len(h), i, dtype=np.int64))
        frame_rows.append(rows)
    if not fut:
        raise ConfigError("no logs to build windows from")
    features = {sub: {k: np.concatenate(v) for k, v in cols.items()} for sub, cols in feats.items()}
    keys = {"road_test_id": np.concatenate(keys_log), "obstacle_id": np.concatenate(keys_obs),
            "timestamp_ns": np.concatenate(keys_ts)}
    data = TrainingData(features, np.concatenate(fut).astype(np.float64), np.concatenate(val), cfg.annotate.step_s,
                        keys=keys, log_index=np.concatenate(log_index),
                        labels={k: np.concatenate(v) for k, v in scene_cols.items()} if scenes is not None else None,
                        sequences=_side_sequences(scenes), frames=list(histories),
                        frame_rows=np.concatenate(frame_rows).astype(np.int64))
    if training and len(data) > cfg.training.max_samples:
        rng = np.random.default_rng(cfg.training.seed)
        data = data.take(np.sort(rng.choice(len(data), cfg.training.max_samples, replace=False)))
        keys = data.keys
    return data, keys


def _side_sequences(scenes: list[FeatureTable] | None) -> list[list[list[int]]] | None:
    sides = [getattr(t, "side", None) for t in scenes or []]
    return [side.sequences for side in sides] if sides and all(side is not None for side in sides) else None


def build_models(cfg: JobConfig) -> dict[str, PredictionModel]:
    return {name: model_class(name).from_overrides(cfg.model_overrides.get(name)) for name in cfg.models}


def skip_reason(model: PredictionModel, data: TrainingData) -> str | None:
    """Why a model cannot train or evaluate on these rows, or None when it can."""
    for sub in model.consumes:
        if sub == "semantic_map":
            if data.rasters is None:
                return ("needs the semantic-map raster of one map: the job's area has no map, or its logs are "
                        "on several (a base job)")
        elif sub not in data.features:
            if sub in MAP_SUB_KEYS:
                return f"needs the {sub!r} features, and the job's area (or one of its base areas) has no map"
            return f"needs the {sub!r} features, which these rows do not carry"
    label = getattr(model, "label_column", None)
    if label is not None and (data.labels is None or label not in data.labels or not (data.labels[label] >= 0).any()):
        return f"no rows carry a {label!r} label"
    if not model.applies_to(data).any():
        return "no rows of the kind this model predicts (e.g. no pedestrians in these logs)"
    return None


def fit_models(cfg: JobConfig, data: TrainingData, progress: Progress = _noop,
               warm_start: dict[str, PredictionModel] | None = None,
               checkpoints: Callable[[str], Any] | None = None) -> tuple[dict[str, PredictionModel], dict[str, Any]]:
    """Fit every configured model that applies; the others are reported as skipped, with the reason.
    `checkpoints(name)` gives a learned model the place to keep its per-epoch state (resume on retry)."""
    models = build_models(cfg)
    fitted: dict[str, PredictionModel] = {}
    stats: dict[str, Any] = {}
    for i, (name, model) in enumerate(models.items()):
        reason = skip_reason(model, data)
        if reason is not None:
            stats[name] = {"skipped": reason}
            continue
        source = (warm_start or {}).get(name)
        warm = source is not None and model.warm_start_from(source)
        if hasattr(model, "progress"):
            model.progress = _sub_progress(progress, i, len(models), name)
        if checkpoints is not None and hasattr(model, "checkpoint"):
            model.checkpoint = checkpoints(name)
        t0 = time.perf_counter()
        stats[name] = {**model.fit(data), "fit_seconds": round(time.perf_counter() - t0, 2), "warm_started": warm}
        fitted[name] = model
        progress((i + 1) / len(models), {"models_trained": len(fitted), "model": name,
                                         "samples": int(len(data.future_xy))})
    return fitted, stats


def _sub_progress(progress: Progress, index: int, count: int, name: str) -> Progress:
    def report(fraction: float, counters: dict[str, Any]) -> None:
        progress((index + fraction) / count, {"model": name, **counters})

    return report


def tune_models(
    cfg: JobConfig, models: dict[str, PredictionModel], data: TrainingData, progress: Progress = _noop
) -> dict[str, Any]:
    """Tune what each model family tunes on held-in data (its registry tune hook); returns what was
    chosen and why, per model."""
    report: dict[str, Any] = {}
    for name, model in models.items():
        hook = family(name).tune_hook()
        if hook is not None:
            report[name] = hook(cfg.tune, cfg.annotate.step_s, model, data, progress)
    return report


def evaluate_models(
    cfg: JobConfig, models: dict[str, PredictionModel], data: TrainingData, progress: Progress = _noop
) -> dict[str, Any]:
    """Every model on the same held-out windows: trajectory models by ADE/FDE (overall, moving, per
    type and behaviour, plus NLL and calibration where they output covariances); class models by top-1
    accuracy and NLL beside their heuristic baseline on the same rows."""
    results: dict[str, Any] = {}
    for i, (name, model) in enumerate(models.items()):
        reason = skip_reason(model, data)
        if reason is not None:
            results[name] = {"skipped": reason}
        elif model.output == OutputKind.CLASS_PROBABILITIES:
            results[name] = _evaluate_classes(model, data)
        else:
            results[name] = _evaluate_trajectories(cfg, model, data)
        progress((i + 1) / len(models), {"models_evaluated": i + 1, "windows": int(len(data))})
    return results


def _evaluate_trajectories(cfg: JobConfig, model: PredictionModel, data: TrainingData) -> dict[str, Any]:
    rows = np.flatnonzero(model.applies_to(data))
    sub = data.take(rows) if len(rows) < len(data) else data
    steps = min(int(round(max(cfg.evaluation.horizons_s) / cfg.annotate.step_s)), sub.future_xy.shape[1])
    hist = sub.features["history"]
    t0 = time.perf_counter()
    pred = model.predict_data(sub, steps)
    seconds = time.perf_counter() - t0
    behaviour = None if sub.labels is None else sub.labels.get("behaviour")
    out = evaluate_predictions(pred.points, sub.future_xy, sub.future_valid, hist["type"], hist["history_xy"][:, -1],
                               cfg.evaluation, behaviour, pred.modes, pred.probabilities).as_dict()
    out["windows"] = int(len(rows))
    out["predict_seconds"] = round(seconds, 3)
    if pred.covariances is not None:
        out["uncertainty"] = [gaussian_metrics(pred.points, pred.covariances, sub.future_xy, sub.future_valid, h,
                                               cfg.annotate.step_s) for h in cfg.evaluation.horizons_s]
    return out


def _evaluate_classes(model: PredictionModel, data: TrainingData) -> dict[str, Any]:
    from core.evaluation.classification import class_metrics
    from core.models import class_heuristics

    labels = data.labels[model.label_column]
    out = {"label": model.label_column, "model": class_metrics(model.predict_classes(data), labels)}
    heuristic = family(model.name).class_baseline
    if heuristic is not None:
        fn_name, sub = heuristic
        out["baseline"] = {"name": fn_name,
                           **class_metrics(getattr(class_heuristics, fn_name)(data.features[sub]), labels)}
    return out

