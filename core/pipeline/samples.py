"""Sample predictions: a few held-out windows with everything a person needs to see what the models do
there: the obstacle's semantic-map raster, its history and ground-truth future, each trajectory
model's prediction (with its per-step covariance where the model has one) and the top-k trajectories
the generator proposes under the area's tuned cost.

Bounded and deterministic: at most SampleConfig.count windows, chosen by rule (one per behaviour of the
paper's Table II first, then evenly over the rest), never at random, so a retried evaluate stage writes
the same document. The rasterizer and the generator are the ones training, evaluation and the vehicle
use (core.raster.render_raster, core.trajectory.generate); only the crop is wider, so that an 8 s
future stays in view (the static layer, and so every pixel of the map, is the same).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.checks import number
from core.evaluation.metrics import BEHAVIOUR_GROUPS, TYPE_NAMES
from core.evaluation.sample_views import SampleView, views
from core.labels.lane_geometry import LaneGeometry
from core.logs.contract import DriveLog
from core.models.base import OutputKind, PredictionModel, TrainingData
from core.pipeline import indirect
from core.pipeline.config import JobConfig
from core.pipeline.steps import skip_reason
from core.raster.config import RasterConfig
from core.raster.source import SceneRasterSource
from core.trajectory.cost import CostWeights
from core.trajectory.generate import candidates_batch, posterior

SAMPLES_FORMAT = "fleetcast-samples/1"


@dataclass(frozen=True, slots=True)
class SampleConfig:
    count: int = 4
    # Windows need this much ground truth, so every sample shows a real future to compare with.
    min_future_s: float = 3.0
    # The view: 80 m at 0.25 m/px, 60 m of it ahead of the target (the training crop is 40 m, 30 ahead).
    extent_m: float = 80.0
    ahead_m: float = 60.0
    output_px: int = 320

    def __post_init__(self) -> None:
        number("samples", "count", self.count, 0, 12, integer=True)
        number("samples", "min_future_s", self.min_future_s, 0.0, 20.0, open_lo=True)

    def raster(self, training: RasterConfig) -> RasterConfig:
        """The training raster config with this wider crop; RasterConfig validates the numbers."""
        return dataclasses.replace(training, extent_m=self.extent_m, ahead_m=self.ahead_m, output_px=self.output_px)


def choose_rows(data: TrainingData, min_future_steps: int, count: int, moving_threshold_m: float) -> np.ndarray:
    """Vehicle windows with a full `min_future_steps` future that move more than the threshold: one per
    behaviour group (the middle one of each, in row order), then evenly spaced over the remainder."""
    hist = data.features["history"]
    steps = min(min_future_steps, data.future_xy.shape[1])
    full = data.future_valid[:, :steps].all(axis=1)
    moved = np.linalg.norm(data.future_xy[:, steps - 1] - hist["history_xy"][:, -1], axis=-1) > moving_threshold_m
    pool = np.flatnonzero((hist["type"] == indirect.VEHICLE) & full & moved)
    if len(pool) == 0 or count == 0:
        return np.zeros(0, np.int64)
    chosen: list[int] = []
    behaviour = None if data.labels is None else data.labels.get("behaviour")
    if behaviour is not None:
        for codes in BEHAVIOUR_GROUPS.values():
            group = pool[np.isin(behaviour[pool], codes)]
            if len(group) and len(chosen) < count:
                chosen.append(int(group[len(group) // 2]))
    rest = np.setdiff1d(pool, chosen)
    need = count - len(chosen)
    if need > 0 and len(rest):
        chosen += [int(rest[i]) for i in np.unique(np.linspace(0, len(rest) - 1, min(need, len(rest))).astype(int))]
    return np.array(sorted(chosen), dtype=np.int64)


def predictions(models: dict[str, PredictionModel], data: TrainingData, steps: int) -> list[dict[str, Any]]:
    """Per row of `data`, {model: {"xy", "cov"}} for every trajectory model that evaluates on it; a
    multi-modal model adds "modes" (each mode's points, most probable first) and "probabilities"."""
    out: list[dict[str, Any]] = [{} for _ in range(len(data))]
    for name, model in models.items():
        if model.output != OutputKind.TRAJECTORY or skip_reason(model, data) is not None:
            continue
        rows = np.flatnonzero(model.applies_to(data))
        if len(rows) == 0:
            continue
        pred = model.predict_data(data.take(rows), steps)
        for k, r in enumerate(rows.tolist()):
            cov = None if pred.covariances is None else _round(pred.covariances[k], 4)
            out[r][name] = {"xy": _round(pred.points[k], 3), "cov": cov}
            if pred.modes is not None:
                out[r][name]["modes"] = _round(pred.modes[k], 3)
                out[r][name]["probabilities"] = _round(pred.probabilities[k], 4)
    return out


def generated(cfg: JobConfig, models: dict[str, PredictionModel], data: TrainingData, geom: LaneGeometry,
              weights: CostWeights, logs: list[DriveLog] | None, steps: int) -> list[list[dict[str, Any]]] | None:
    """Per row, the generator's top-k trajectories (most probable first) under `weights`; None where
    the indirect pipeline cannot run on these rows (no map columns)."""
    if indirect.skip_reason(data) is not None:
        return None
    rows = np.arange(len(data))
    # The evaluation's own intention priors (the class models, else uniform), on these rows only.
    inputs = indirect.row_inputs(data, rows, geom, cfg, indirect._priors(models, data))
    plans = indirect.ego_plans(data, rows, logs, cfg)
    batch = candidates_batch([s for s, _ in inputs], [i for _, i in inputs], cfg.generation, plans, full=False)
    out = []
    for cands in batch:
        post = posterior(cands, weights, cfg.generation.top_k)
        out.append([{"xy": _round(cands.trajectory(int(c))[1: steps + 1], 3), "probability": round(float(p), 4),
                     "intention": cands.names[int(cands.intention[int(c)])]}
                    for c, p in zip(post.top, post.top_probability, strict=True)])
    return out


def sample_document(cfg: JobConfig, models: dict[str, PredictionModel], data: TrainingData,
                    rasters: SceneRasterSource | None, training_raster: RasterConfig, geom: LaneGeometry | None = None,
                    weights: CostWeights | None = None, logs: list[DriveLog] | None = None,
                    config: SampleConfig = SampleConfig()) -> dict[str, Any]:
    """The samples of one evaluation (JSON types only). `rasters`, `geom` and `weights` are None for an
    area without a map or a tuned cost: the document then says what is missing instead of a picture."""
    step_s = cfg.annotate.step_s
    steps = min(int(round(max(cfg.evaluation.horizons_s) / step_s)), data.future_xy.shape[1])
    rows = choose_rows(data, int(round(config.min_future_s / step_s)), config.count,
                       cfg.evaluation.moving_threshold_m)
    view_cfg = config.raster(training_raster)
    sub = data.take(rows)
    shown: list[SampleView] = views(rasters, sub, view_cfg)
    preds = predictions(models, sub, steps)
    gen = None if geom is None or weights is None or not len(rows) else generated(cfg, models, sub, geom, weights,
                                                                                 logs, steps)
    hist = sub.features["history"]
    behaviour = None if sub.labels is None else sub.labels.get("behaviour")
    samples = []
    for k in range(len(rows)):
        valid_h = hist["history_valid"][k]
        valid_f = sub.future_valid[k, :steps]
        samples.append({
            "road_test_id": str(sub.keys["road_test_id"][k]), "obstacle_id": str(sub.keys["obstacle_id"][k]),
            "timestamp_ns": int(sub.keys["timestamp_ns"][k]), "type": TYPE_NAMES.get(int(hist["type"][k]), "unknown"),
            "behaviour": None if behaviour is None else _behaviour_name(int(behaviour[k])),
            "raster_png": shown[k].png_base64, "world_to_raster": _round(shown[k].world_to_raster, 6),
            "history_xy": _round(hist["history_xy"][k][valid_h], 3),
            "future_xy": _round(sub.future_xy[k, :steps][valid_f], 3),
            "predictions": preds[k], "generated": None if gen is None else gen[k],
        })
    missing = [what for what, absent in (("raster", rasters is None), ("generated", gen is None)) if absent]
    return {"format": SAMPLES_FORMAT, "step_s": step_s, "horizon_s": round(steps * step_s, 6),
            "view": view_cfg.as_dict(), "missing": missing,
            "generation_theta": None if weights is None else "tuned", "samples": samples}


def _behaviour_name(code: int) -> str | None:
    return next((name for name, codes in BEHAVIOUR_GROUPS.items() if code in codes), None)


def _round(a: np.ndarray, digits: int) -> list:
    return np.round(np.asarray(a, dtype=np.float64), digits).tolist()
