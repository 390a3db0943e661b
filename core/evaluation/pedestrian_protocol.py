"""Leave-one-scene-out evaluation of a pedestrian model against constant velocity (ETH/UCY style).

Per scene: train on every other scene, predict the held-out scene's windows with the model and with
core.models.constant_velocity on the same rows, report ADE/FDE per horizon with the window count.
Feature tables come from the product's own path (read_log → tracks_from_log → history, pedestrian
neighbourhood, annotation), joined row for row by key as core.pipeline.steps.windows_for joins them.

Windows at annotated instants are also scored on their own: between two annotations the resampled
position is interpolated towards the next one, so a window there already holds up to one interval of
its future; at an annotated instant it holds none (core.importers.eth_ucy).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.errors import ConfigError
from core.evaluation.metrics import EvaluationConfig, HorizonMetrics, horizon_metrics, select_windows
from core.features.annotate import AnnotateConfig, annotate_tracks
from core.features.history import HistoryConfig, extract_history
from core.features.pedestrian import PedestrianNeighbourhoodConfig, extract_pedestrian_neighbourhood
from core.features.table import FeatureTable
from core.logs.reader import read_log
from core.logs.tracks import tracks_from_log
from core.models.base import PredictionModel, TrainingData, TrajectoryPrediction
from core.models.constant_velocity import ConstantVelocityModel

BASELINE = "constant_velocity"
# The product's feature defaults (2 s history, K = 8 neighbours); labels only as far as the longest horizon.
HISTORY, NEIGHBOURHOOD, LABELS = HistoryConfig(), PedestrianNeighbourhoodConfig(), AnnotateConfig(horizon_s=3.0)


@dataclass(slots=True)
class SceneTables:
    scene: str
    history: FeatureTable
    pedestrian: FeatureTable
    labels: FeatureTable


@dataclass(frozen=True, slots=True)
class ProtocolConfig:
    horizons_s: tuple[float, ...] = (1.0, 3.0)
    eval_stride_steps: int = 10  # one window per person per second
    train_every_steps: int = 2
    min_history_points: int = 2
    step_s: float = 0.1
    annotated_every_ns: int | None = 400_000_000  # None: the data has no annotation grid
    # Score every n-th predicted point only, at n * step_s: 4 gives the literature's 0.4 s grid.
    score_every_steps: int = 1
    mode_counts: tuple[int, ...] = (1, 6)  # the k of minADE_k / minFDE_k (the literature reports k = 20)


@dataclass(slots=True)
class FoldResult:
    scene: str  # held out
    train_windows: int
    eval_windows: int
    seconds: float
    metrics: dict[str, list[HorizonMetrics]]  # model name → per horizon, every evaluation window
    annotated: dict[str, list[HorizonMetrics]] = field(default_factory=dict)  # windows at annotated instants
    fit: dict[str, Any] = field(default_factory=dict)


def scene_tables(log_path: Path, history: HistoryConfig = HISTORY,
                 pedestrian: PedestrianNeighbourhoodConfig = NEIGHBOURHOOD,
                 annotate: AnnotateConfig = LABELS) -> SceneTables:
    log = read_log(log_path)
    scene = log.metadata.road_test_id or Path(log_path).stem
    tracks = tracks_from_log(log)
    return SceneTables(scene, extract_history(scene, tracks, history),
                       extract_pedestrian_neighbourhood(scene, tracks, pedestrian),
                       annotate_tracks(scene, tracks, annotate))


def stack_windows(scenes: Sequence[SceneTables], rows_of: Callable[[FeatureTable], np.ndarray],
                  step_s: float) -> TrainingData:
    """The chosen rows of several scenes as one TrainingData with `history` and `pedestrian` features;
    log_index is the scene's position in `scenes` (validation splits hold out whole scenes)."""
    feats: dict[str, dict[str, list[np.ndarray]]] = {"history": {}, "pedestrian": {}}
    fut, val, log_index, obstacle, stamps, road, frame_rows = [], [], [], [], [], [], []
    for i, s in enumerate(scenes):
        rows = rows_of(s.history)
        frame_rows.append(rows)
        h = s.history.take(rows)
        for sub, table in (("history", h), ("pedestrian", s.pedestrian.take(s.pedestrian.align_to(h)))):
            for name, col in table.columns.items():
                feats[sub].setdefault(name, []).append(col)
        lab = s.labels.align_to(h)
        fut.append(s.labels.columns["future_xy"][lab])
        val.append(s.labels.columns["future_valid"][lab])
        log_index.append(np.full(len(h), i, dtype=np.int64))
        obstacle.append(h.obstacle_ids)
        stamps.append(h.timestamps_ns)
        road.append(np.full(len(h), s.scene))
    features = {sub: {k: np.concatenate(v) for k, v in cols.items()} for sub, cols in feats.items()}
    keys = {"road_test_id": np.concatenate(road), "obstacle_id": np.concatenate(obstacle),
            "timestamp_ns": np.concatenate(stamps)}
    # Each scene's whole history table rides along: the scene model reads a window's neighbours there.
    return TrainingData(features, np.concatenate(fut).astype(np.float64), np.concatenate(val), step_s, keys=keys,
                        log_index=np.concatenate(log_index), frames=[s.history for s in scenes],
                        frame_rows=np.concatenate(frame_rows).astype(np.int64))


def window_rows(stride_steps: int, min_history_points: int) -> Callable[[FeatureTable], np.ndarray]:
    cfg = EvaluationConfig(stride_steps=stride_steps, min_history_points=min_history_points)
    return lambda t: select_windows(t.timestamps_ns, t.obstacle_ids, t.columns["history_valid"], cfg)


def leave_one_scene_out(scenes: Sequence[SceneTables], make_model: Callable[[], PredictionModel],
                        cfg: ProtocolConfig = ProtocolConfig(),
                        report: Callable[[FoldResult], None] | None = None) -> list[FoldResult]:
    """One fold per scene, in the given order; `report` sees each fold as it finishes."""
    if len(scenes) < 2:
        raise ConfigError("leave-one-scene-out needs at least two scenes", scenes=len(scenes))
    train_rows = window_rows(cfg.train_every_steps, cfg.min_history_points)
    eval_rows = window_rows(cfg.eval_stride_steps, cfg.min_history_points)
    every = cfg.score_every_steps
    grid = slice(every - 1, None, every)
    folds = []
    for held in range(len(scenes)):
        t0 = time.perf_counter()
        train = stack_windows([s for i, s in enumerate(scenes) if i != held], train_rows, cfg.step_s)
        test = stack_windows([scenes[held]], eval_rows, cfg.step_s)
        model = make_model()
        fit = model.fit(train)
        test = test.take(np.flatnonzero(model.applies_to(test)))
        steps = int(round(max(cfg.horizons_s) / cfg.step_s))
        preds = {model.name: model.predict_data(test, steps),
                 BASELINE: ConstantVelocityModel().predict_data(test, steps)}
        on_grid = np.ones(len(test), bool) if cfg.annotated_every_ns is None else \
            test.keys["timestamp_ns"] % cfg.annotated_every_ns == 0

        def score(rows: np.ndarray, preds: dict[str, TrajectoryPrediction] = preds,
                  test: TrainingData = test) -> dict[str, list[HorizonMetrics]]:
            out = {}
            for name, p in preds.items():
                modes = None if p.modes is None else p.modes[rows][:, :, grid]
                probs = None if p.probabilities is None else p.probabilities[rows]
                out[name] = [horizon_metrics(p.points[rows][:, grid], test.future_xy[rows][:, grid],
                                             test.future_valid[rows][:, grid], h, cfg.step_s * every, modes, probs,
                                             cfg.mode_counts) for h in cfg.horizons_s]
            return out

        fold = FoldResult(scenes[held].scene, len(train), len(test), time.perf_counter() - t0,
                          score(np.ones(len(test), bool)), score(on_grid), fit)
        folds.append(fold)
        if report is not None:
            report(fold)
    return folds
