"""The train, tune and evaluate stages: load a job's rows from the feature store, call core, store
content-addressed results (a redelivered or retried task finds its finished output and reuses it)."""

from __future__ import annotations

import functools
import json
from collections.abc import Callable
from typing import Any

from core.labels.lane_geometry import lane_geometry
from core.logs.tracks import tracks_from_log
from core.models.base import PredictionModel, TrainingData
from core.pipeline import indirect, steps
from core.pipeline.samples import sample_document
from core.raster.errors import StaticLayerTooLarge
from core.raster.source import SceneRasterSource
from storage import artifact_keys
from storage import repositories as repo
from storage.blobs import BlobStore
from storage.db import session_scope
from storage.raster_cache import static_layer
from workers.context import LogRef, StageContext
from workers.model_store import load_models, save_models
from workers.training_data import RASTER_CONFIG, job_rows
from workers.warm_start import models_from_archive, source_models


def train(ctx: StageContext) -> tuple[str | None, dict[str, Any]]:
    prefix = ctx.models_prefix("train")
    if ctx.blobs.exists(artifact_keys.models_document(prefix)):
        _, extra = load_models(ctx.blobs, prefix)
        return prefix, {"reused": True, "samples": extra.get("samples")}
    configured = steps.build_models(ctx.cfg)
    data = job_rows(ctx, ctx.train_logs, training=True, models=configured)
    warm = source_models(ctx)
    checkpoints = {name: BlobCheckpoint(ctx.blobs, artifact_keys.checkpoint(prefix, name)) for name in configured}
    models, fit_stats = steps.fit_models(ctx.cfg, data, ctx.progress, warm, checkpoints.get)
    save_models(ctx.blobs, prefix, models, {"fit": fit_stats, "samples": int(len(data))})
    for ckpt in checkpoints.values():  # the final weights are in the models' artifacts now
        ckpt.discard()
    skipped = sorted(n for n, s in fit_stats.items() if "skipped" in s)
    return prefix, {"samples": int(len(data)), "models_trained": len(models), "models_skipped": len(skipped)}


class BlobCheckpoint:
    """A learned model's per-epoch training state in the blob store (core.models.neural.training.fit)."""

    def __init__(self, blobs: BlobStore, key: str) -> None:
        self.blobs, self.key = blobs, key

    def load(self) -> bytes | None:
        return self.blobs.get_bytes(self.key) if self.blobs.exists(self.key) else None

    def save(self, data: bytes) -> None:
        self.blobs.put_bytes(self.key, data)  # atomic: a crash mid-write leaves the previous epoch's state

    def discard(self) -> None:
        if self.blobs.exists(self.key):
            self.blobs.delete(self.key)


def tune(ctx: StageContext) -> tuple[str | None, dict[str, Any]]:
    prefix = ctx.models_prefix("tune")
    if ctx.blobs.exists(artifact_keys.models_document(prefix)):
        return prefix, {"reused": True}
    models, extra = load_models(ctx.blobs, ctx.models_prefix("train"))
    data = job_rows(ctx, ctx.train_logs, training=False)
    tuning = steps.tune_models(ctx.cfg, models, data, _half(ctx.progress, 0))
    amap = ctx.area_map()
    if amap is None:
        tuning["trajectory_cost"] = {"skipped": "the area has no map: trajectories are generated along its lanes"}
    else:
        # Generation runs on the area's lanes: a base job tunes its cost on this area's own logs only.
        own = ctx.own_train_logs
        own_data = data if len(own) == len(ctx.train_logs) else job_rows(ctx, own, training=False)
        tuning["trajectory_cost"] = indirect.tune_cost_weights(ctx.cfg, models, own_data, lane_geometry(amap.index),
                                                               _half(ctx.progress, 1), _logs(ctx, own))
    save_models(ctx.blobs, prefix, models, {**extra, "tuning": tuning})
    cost = tuning["trajectory_cost"]
    return prefix, {"windows": int(len(data)), "models_tuned": len(tuning),
                    "cost_datums": (cost.get("datums") or {}).get("used", 0)}


def _logs(ctx: StageContext, refs: list[LogRef]) -> list:
    """The decoded logs, in the order job_rows stacks them (their ego plans feed the collision term)."""
    return [ctx.drive_log(ref) for ref in refs]


def _half(progress, index: int):  # noqa: ANN001, ANN202 - the stage's progress callback
    """The first or second half of a stage's progress bar."""
    return lambda f, counters: progress(0.5 * (index + f), counters)


def evaluate(ctx: StageContext) -> tuple[str | None, dict[str, Any]]:
    key = ctx.evaluation_key()
    stable = _stable_bundle(ctx)
    need_stable = stable is not None and not ctx.blobs.exists(ctx.stable_key(stable[0]))
    need_samples = not ctx.blobs.exists(ctx.samples_key())
    if ctx.blobs.exists(key) and not need_stable and not need_samples:
        return key, {"reused": True}
    models, tuned = load_models(ctx.blobs, ctx.models_prefix("tune"))
    source = source_models(ctx)
    stable_models = models_from_archive(ctx.blobs, stable[1]) if stable is not None else None
    data = job_rows(ctx, ctx.eval_logs, training=False,
                    models={**models, **(source or {}), **(stable_models or {})})
    eval_logs = functools.cache(lambda: _logs(ctx, ctx.eval_logs))  # decoded once, for generation and samples
    if not ctx.blobs.exists(key):
        metrics = steps.evaluate_models(ctx.cfg, models, data, _half(ctx.progress, 0))
        cost = tuned.get("tuning", {}).get("trajectory_cost", {})
        amap = ctx.area_map()
        if amap is not None and "weights" in cost:
            metrics.update(indirect.evaluate_generation(ctx.cfg, models, data, lane_geometry(amap.index),
                                                        indirect.weights_from_tuning(cost), _half(ctx.progress, 1),
                                                        eval_logs()))
        doc: dict[str, Any] = {"metrics": metrics, "windows": int(len(data))}
        if source:
            # The source area's bundle, unchanged, on this area's held-out rows: what adaptation gains.
            doc["zero_shot"] = {"bundle_id": ctx.spec.warm_start_bundle_id,
                                "metrics": steps.evaluate_models(ctx.cfg, _comparable(source, models), data)}
        ctx.blobs.put_bytes(key, json.dumps(doc).encode())
    if need_samples:
        ctx.blobs.put_bytes(ctx.samples_key(), json.dumps(_samples(ctx, models, tuned, data, eval_logs)).encode())
    if stable is not None and stable_models is not None:
        # The stable bundle's models on the same rows: what promotion compares this job's bundle with.
        comparison = {"bundle_id": stable[0], "version": stable[2],
                      "metrics": steps.evaluate_models(ctx.cfg, _comparable(stable_models, models), data)}
        ctx.blobs.put_bytes(ctx.stable_key(stable[0]), json.dumps(comparison).encode())
    return key, {"windows": int(len(data)), "models_evaluated": len(models),
                 "stable_compared": stable[2] if stable is not None else None}


def _samples(ctx: StageContext, models: dict[str, PredictionModel], tuned: dict[str, Any], data: TrainingData,
             eval_logs: Callable[[], list]) -> dict[str, Any]:
    """A few held-out windows drawn for the report page (core/pipeline/samples.py)."""
    amap = ctx.area_map()
    if amap is None:
        return sample_document(ctx.cfg, models, data, None, RASTER_CONFIG)
    logs = eval_logs()
    # The rows' own raster source where a semantic-map model made one; else one over the same layer.
    rasters = data.rasters
    if rasters is None:
        try:
            layer = static_layer(ctx.blobs, amap.sha256, amap.graph, RASTER_CONFIG)
            rasters = SceneRasterSource(layer, RASTER_CONFIG, [tracks_from_log(log) for log in logs])
        except StaticLayerTooLarge:
            # A map larger than one layer (e.g. road sections tiled side by side) draws its samples without
            # the picture, and the document says so ("missing"), rather than failing the evaluation.
            rasters = None
    cost = tuned.get("tuning", {}).get("trajectory_cost", {})
    weights = indirect.weights_from_tuning(cost)["tuned"] if "weights" in cost else None
    return sample_document(ctx.cfg, models, data, rasters, RASTER_CONFIG, lane_geometry(amap.index), weights, logs)


def _stable_bundle(ctx: StageContext) -> tuple[str, str, int] | None:
    """(id, archive key, version) of the area's stable bundle, or None (none yet, or it is this job's)."""
    with session_scope() as s:
        row = repo.stable_bundle(s, ctx.area_id)
        if row is None or row.job_id == ctx.job_id:
            return None
        return row.id, row.archive_key, row.version


def _comparable(source: dict[str, PredictionModel], models: dict[str, PredictionModel]) -> dict[str, PredictionModel]:
    return {name: m for name, m in source.items() if name in models}

