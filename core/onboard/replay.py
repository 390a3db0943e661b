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
from core.onboard.predictor import VEHICLE, FrameRows, ObstaclePrediction, Predictor
from core.onboard.scene import FrameScene


@dataclass(slots=True)
class Replay:
    frames: list[tuple[int, list[ObstaclePrediction]]]  # (timestamp_ns, dispatched predictions)
    metrics: dict[str, Any] = field(default_factory=dict)  # model → evaluate-stage format
    windows: int = 0


def replay(predictor: Predictor, log: DriveLog, evaluation: EvaluationConfig | None = None,
           annotate: AnnotateConfig | None = None) -> Replay:
    evaluation, annotate = evaluation or EvaluationConfig(), annotate or AnnotateConfig()
    frames, observed = [], []
    for frame in log.frames:
        rows = predictor.observe(frame)
        frames.append((frame.timestamp_ns, predictor.predict_rows(rows)))
        observed.append(rows)
    rows = _stack(observed)
    h = rows.history
    windows = select_windows(h.timestamps_ns, h.obstacle_ids, h.columns["history_valid"], evaluation)
    labels = annotate_tracks(log.metadata.road_test_id, tracks_from_log(log), annotate)
    metrics = {}
    for name in predictor.runners:
        # Generation predicts vehicles only, as the report's generation rows do.
        sel = windows[h.columns["type"][windows] == VEHICLE] if name == "generation" else windows
        sub = rows.take(sel)
        at = labels.align_to(sub.history)
        future, valid = labels.columns["future_xy"][at], labels.columns["future_valid"][at]
        steps = min(int(round(max(evaluation.horizons_s) / annotate.step_s)), future.shape[1])
        points, _ = predictor.run(name, sub)
        hist = sub.history.columns
        metrics[name] = evaluate_predictions(points[:, :steps], future[:, :steps], valid[:, :steps], hist["type"],
                                             hist["history_xy"][:, -1], evaluation).as_dict()
    return Replay(frames, metrics, int(len(windows)))


def _stack(frames: list[FrameRows]) -> FrameRows:
    tables = [f.history for f in frames]
    names = tables[0].columns
    history = FeatureTable("onboard", np.concatenate([t.obstacle_ids for t in tables]),
                           np.concatenate([t.timestamps_ns for t in tables]),
                           {k: np.concatenate([t.columns[k] for t in tables]) for k in names})
    scenes = [f.scene for f in frames if f.scene is not None]
    if not scenes:
        return FrameRows(history, None)
    # Candidate ids index each frame's own sequence list: shift them onto the concatenated one.
    sequences, shifted = [], []
    for sc in scenes:
        ids = sc.labels["lane_sequence_candidates"]
        shifted.append(np.where(ids >= 0, ids + len(sequences), -1))
        sequences += sc.sequences
    labels = {k: np.concatenate([sc.labels[k] for sc in scenes]) for k in scenes[0].labels}
    labels["lane_sequence_candidates"] = np.concatenate(shifted)
    features = {sub: {k: np.concatenate([sc.features[sub][k] for sc in scenes]) for k in cols}
                for sub, cols in scenes[0].features.items()}
    return FrameRows(history, FrameScene(features, labels, sequences))
