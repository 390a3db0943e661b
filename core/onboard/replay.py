"""Replay a drive log through the onboard Predictor, as a vehicle would run it, and measure it.

Every frame goes through the buffers in order. The evaluation windows are the report's: the same
selection function (core.evaluation.metrics.select_windows) over the same history rows, with the
futures the annotation takes from the log itself. Each model of the bundle is run on every window,
as the evaluation stage does, so the figures can be set beside the report's model by model; the
dispatched predictions (one model per obstacle) are what the vehicle would act on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.evaluation.metrics import EvaluationConfig, evaluate_predictions, select_windows
from core.features.annotate import AnnotateConfig, annotate_tracks
from core.features.table import FeatureTable
from core.logs.contract import DriveLog
from core.logs.tracks import tracks_from_log
from core.onboard.predictor import ObstaclePrediction, Predictor


@dataclass(slots=True)
class Replay:
    frames: list[tuple[int, list[ObstaclePrediction]]]  # (timestamp_ns, dispatched predictions)
    metrics: dict[str, Any] = field(default_factory=dict)  # model → evaluate-stage format
    windows: int = 0


def replay(predictor: Predictor, log: DriveLog, evaluation: EvaluationConfig | None = None,
           annotate: AnnotateConfig | None = None) -> Replay:
    evaluation, annotate = evaluation or EvaluationConfig(), annotate or AnnotateConfig()
    frames, tables = [], []
    for frame in log.frames:
        frames.append((frame.timestamp_ns, predictor.predict(frame)))
        tables.append(predictor.buffers.history_now())
    rows = _stack(tables)
    windows = select_windows(rows.timestamps_ns, rows.obstacle_ids, rows.columns["history_valid"], evaluation)
    sub = rows.take(windows)
    labels = annotate_tracks(log.metadata.road_test_id, tracks_from_log(log), annotate)
    at = labels.align_to(sub)
    future, valid = labels.columns["future_xy"][at], labels.columns["future_valid"][at]
    steps = min(int(round(max(evaluation.horizons_s) / annotate.step_s)), future.shape[1])
    hist = sub.columns
    metrics = {}
    for name in predictor.runners:
        points, _ = predictor.run(name, hist)
        metrics[name] = evaluate_predictions(points[:, :steps], future[:, :steps], valid[:, :steps], hist["type"],
                                             hist["history_xy"][:, -1], evaluation).as_dict()
    return Replay(frames, metrics, int(len(sub)))


def _stack(tables: list[FeatureTable]) -> FeatureTable:
    names = tables[0].columns
    return FeatureTable("onboard", np.concatenate([t.obstacle_ids for t in tables]),
                        np.concatenate([t.timestamps_ns for t in tables]),
                        {k: np.concatenate([t.columns[k] for t in tables]) for k in names})
