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
from core.logs.contract import TYPE_CODES, DriveLog, EgoPose, PlannedTrajectory
from core.logs.tracks import tracks_from_log
from core.onboard.predictor import VEHICLE, ObstaclePrediction, Predictor
from core.onboard.rows import stack_rows


@dataclass(slots=True)
class Replay:
    frames: list[tuple[int, list[ObstaclePrediction]]]  # (timestamp_ns, dispatched predictions)
    metrics: dict[str, Any] = field(default_factory=dict)  # model → evaluate-stage format
    windows: int = 0


def replay(predictor: Predictor, log: DriveLog, evaluation: EvaluationConfig | None = None,
           annotate: AnnotateConfig | None = None) -> Replay:
    evaluation, annotate = evaluation or EvaluationConfig(), annotate or AnnotateConfig()
    predictor.inputs_for_every_model()
    frames, observed = [], []
    localization = Localization(log)
    for frame in log.frames:
        rows = predictor.observe(frame, *localization.at(frame.timestamp_ns))
        frames.append((frame.timestamp_ns, predictor.predict_rows(rows)))
        observed.append(rows)
    rows = stack_rows(observed)
    h = rows.history
    windows = select_windows(h.timestamps_ns, h.obstacle_ids, h.columns["history_valid"], evaluation)
    labels = annotate_tracks(log.metadata.road_test_id, tracks_from_log(log), annotate)
    metrics = {}
    for name in predictor.runners:
        # Generation predicts vehicles only and the pedestrian model pedestrians, as in the report.
        only = {"generation": VEHICLE, "pedestrian": TYPE_CODES["pedestrian"]}.get(name)
        sel = windows if only is None else windows[h.columns["type"][windows] == only]
        sub = rows.take(sel)
        at = labels.align_to(sub.history)
        future, valid = labels.columns["future_xy"][at], labels.columns["future_valid"][at]
        steps = min(int(round(max(evaluation.horizons_s) / annotate.step_s)), future.shape[1])
        pred = predictor.run(name, sub)
        hist = sub.history.columns
        modes = None if pred.modes is None else pred.modes[:, :, :steps]
        metrics[name] = evaluate_predictions(pred.points[:, :steps], future[:, :steps], valid[:, :steps],
                                             hist["type"], hist["history_xy"][:, -1], evaluation,
                                             modes=modes, probabilities=pred.probabilities).as_dict()
    return Replay(frames, metrics, int(len(windows)))


class Localization:
    """The ego's messages of a log as the frames meet them: the pose nearest each frame (as the
    annotation takes it) and the latest plan not newer than it."""

    def __init__(self, log: DriveLog) -> None:
        self.poses = sorted(log.ego_poses, key=lambda p: p.timestamp_ns)
        self.plans = sorted(log.plans, key=lambda p: p.timestamp_ns)
        self.pose_ts = np.array([p.timestamp_ns for p in self.poses], np.int64)
        self.plan_ts = np.array([p.timestamp_ns for p in self.plans], np.int64)

    def at(self, t_ns: int) -> tuple[EgoPose | None, PlannedTrajectory | None]:
        pose = plan = None
        if len(self.poses):
            j = int(np.searchsorted(self.pose_ts, t_ns))
            near = [k for k in (j - 1, j) if 0 <= k < len(self.poses)]
            pose = self.poses[min(near, key=lambda k: (abs(int(self.pose_ts[k]) - t_ns), k))]
        k = int(np.searchsorted(self.plan_ts, t_ns, side="right")) - 1
        if k >= 0:
            plan = self.plans[k]
        return pose, plan
