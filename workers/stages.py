"""Stage bodies: load by id, call core, store content-addressed results. Each stage first looks for
its finished output (same inputs + config hash) so a redelivered or retried task reuses finished work."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from core import __version__ as code_version
from core.errors import ConfigError
from core.features.annotate import annotate_tracks
from core.features.history import extract_history
from core.features.table import FeatureTable
from core.logs.contract import Topics
from core.logs.reader import read_log
from core.logs.tracks import tracks_from_log
from core.models.base import PredictionModel
from core.models.registry import model_class
from core.pipeline import steps
from core.pipeline.config import JobConfig, config_from_dict, config_hash
from storage import repositories as repo
from storage.blobs import BlobStore
from storage.db import session_scope
from storage.feature_store import FeatureStore
from workers.progress import StageProgress


@dataclass(slots=True)
class LogRef:
    id: str
    sha256: str
    blob_key: str
    road_test_id: str
    topics: dict[str, str]


@dataclass(slots=True)
class StageContext:
    job_id: str
    run: int
    area_id: str
    area_name: str
    spec: dict[str, Any]
    cfg: JobConfig
    train_logs: list[LogRef]
    eval_logs: list[LogRef]
    blobs: BlobStore
    progress: StageProgress

    @property
    def features(self) -> FeatureStore:
        return FeatureStore(self.blobs)

    @property
    def all_logs(self) -> list[LogRef]:
        return self.train_logs + self.eval_logs


def load_context(job_id: str, stage: str, run: int, blobs: BlobStore) -> StageContext:
    with session_scope() as s:
        job = repo.job_by_id(s, job_id)
        if job is None:
            raise ConfigError("job not found", job=job_id)
        area = repo.area_by_id(s, job.area_id)
        spec = dict(job.spec)
        rows = repo.logs_by_ids(s, spec["train_log_ids"] + spec["eval_log_ids"])

        def ref(log_id: str) -> LogRef:
            r = rows.get(log_id)
            if r is None:
                raise ConfigError("log of the job no longer exists", job=job_id, log=log_id)
            return LogRef(r.id, r.sha256, r.blob_key, r.road_test_id or r.id, dict(r.topics or {}))

        return StageContext(
            job_id, run, job.area_id, area.name, spec, config_from_dict(spec["config"]),
            [ref(i) for i in spec["train_log_ids"]], [ref(i) for i in spec["eval_log_ids"]],
            blobs, StageProgress(job_id, stage),
        )


def _tracks(ctx: StageContext, log: LogRef):  # noqa: ANN202
    with ctx.blobs.local_copy(log.blob_key) as path:
        drive_log = read_log(path, Topics(**log.topics))
    return tracks_from_log(drive_log)


def _hash_annotate(ctx: StageContext, log: LogRef) -> str:
    return config_hash("labels", code_version, ctx.cfg.as_dict()["annotate"], log.topics)


def _hash_history(ctx: StageContext, log: LogRef) -> str:
    return config_hash("history", code_version, ctx.cfg.as_dict()["history"], log.topics)


def stage_validate(ctx: StageContext) -> tuple[str | None, dict[str, Any]]:
    with session_scope() as s:
        rows = repo.logs_by_ids(s, [log.id for log in ctx.all_logs])
        for log in ctx.all_logs:
            row = rows[log.id]
            if row.area_id != ctx.area_id:
                raise ConfigError("log belongs to another area", log=log.id)
            if row.status != "valid":
                detail = f": {row.reason}" if row.reason else ""
                raise ConfigError(f"log is {row.status}, not valid{detail}", log=log.id)
    return None, {"train_logs": len(ctx.train_logs), "eval_logs": len(ctx.eval_logs)}


@dataclass(frozen=True, slots=True)
class PerLogStage:
    """A stage that computes one feature-store table per log; it fans out as one task per log."""

    subkey: str
    hasher: Callable[[StageContext, LogRef], str]
    build: Callable[[StageContext, str, Any], FeatureTable]
    counter: str


PER_LOG_STAGES: dict[str, PerLogStage] = {
    "annotate": PerLogStage("labels", _hash_annotate,
                            lambda ctx, rid, tracks: annotate_tracks(rid, tracks, ctx.cfg.annotate),
                            "samples_annotated"),
    "extract": PerLogStage("history", _hash_history,
                           lambda ctx, rid, tracks: extract_history(rid, tracks, ctx.cfg.history),
                           "samples_extracted"),
}


def run_log_part(ctx: StageContext, stage: str, log_id: str) -> tuple[int, bool]:
    """One log's table of a per-log stage; returns (samples, reused). A finished table is reused."""
    spec = PER_LOG_STAGES[stage]
    log = next((r for r in ctx.all_logs if r.id == log_id), None)
    if log is None:
        raise ConfigError("log is not part of the job", job=ctx.job_id, log=log_id)
    h = spec.hasher(ctx, log)
    if ctx.features.has(spec.subkey, log.sha256, h):
        return len(ctx.features.get(spec.subkey, log.sha256, h)), True
    table = spec.build(ctx, log.road_test_id, _tracks(ctx, log))
    ctx.features.put(spec.subkey, log.sha256, h, table)
    return len(table), False


def _windows(ctx: StageContext, logs: list[LogRef]):  # noqa: ANN202
    hist = [ctx.features.get("history", log.sha256, _hash_history(ctx, log)) for log in logs]
    labels = [ctx.features.get("labels", log.sha256, _hash_annotate(ctx, log)) for log in logs]
    return steps.windows_for(hist, labels, ctx.cfg)[0]


def _models_key(ctx: StageContext, stage: str) -> str:
    h = config_hash(stage, code_version, ctx.cfg.as_dict(), sorted(log.sha256 for log in ctx.train_logs),
                    [log.topics for log in ctx.train_logs])
    return f"models/{stage}/{h}"


def _save_models(ctx: StageContext, prefix: str, models: dict[str, PredictionModel], extra: dict[str, Any]) -> None:
    import tempfile
    from pathlib import Path

    docs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, model in models.items():
            docs[name] = json.loads(model.export(Path(tmp) / f"{name}.json").read_text())
    # One document holds every model so the stage's output appears atomically, all or nothing.
    ctx.blobs.put_bytes(f"{prefix}/models.json", json.dumps({"models": docs, **extra}, sort_keys=True).encode())


def load_models(blobs: BlobStore, prefix: str) -> tuple[dict[str, PredictionModel], dict[str, Any]]:
    doc = json.loads(blobs.get_bytes(f"{prefix}/models.json"))
    models = {name: model_class(name).load_document(d) for name, d in doc.pop("models").items()}
    return models, doc


def stage_train(ctx: StageContext) -> tuple[str | None, dict[str, Any]]:
    prefix = _models_key(ctx, "train")
    if ctx.blobs.exists(f"{prefix}/models.json"):
        _, extra = load_models(ctx.blobs, prefix)
        return prefix, {"reused": True, "samples": extra.get("samples")}
    data = _windows(ctx, ctx.train_logs)
    models, fit_stats = steps.fit_models(ctx.cfg, data, ctx.progress)
    _save_models(ctx, prefix, models, {"fit": fit_stats, "samples": int(len(data.future_xy))})
    return prefix, {"samples": int(len(data.future_xy)), "models_trained": len(models)}


def stage_tune(ctx: StageContext) -> tuple[str | None, dict[str, Any]]:
    prefix = _models_key(ctx, "tune")
    if ctx.blobs.exists(f"{prefix}/models.json"):
        return prefix, {"reused": True}
    models, extra = load_models(ctx.blobs, _models_key(ctx, "train"))
    data = _windows(ctx, ctx.train_logs)
    tuning = steps.tune_models(ctx.cfg, models, data, ctx.progress)
    _save_models(ctx, prefix, models, {**extra, "tuning": tuning})
    return prefix, {"windows": int(len(data.future_xy)), "models_tuned": len(tuning)}


def _eval_key(ctx: StageContext) -> str:
    h = config_hash("evaluate", _models_key(ctx, "tune"), sorted(log.sha256 for log in ctx.eval_logs))
    return f"reports/evaluate/{h}.json"


def stage_evaluate(ctx: StageContext) -> tuple[str | None, dict[str, Any]]:
    key = _eval_key(ctx)
    if ctx.blobs.exists(key):
        return key, {"reused": True}
    models, _ = load_models(ctx.blobs, _models_key(ctx, "tune"))
    data = _windows(ctx, ctx.eval_logs)
    metrics = steps.evaluate_models(ctx.cfg, models, data, ctx.progress)
    ctx.blobs.put_bytes(key, json.dumps({"metrics": metrics, "windows": int(len(data.future_xy))}).encode())
    return key, {"windows": int(len(data.future_xy)), "models_evaluated": len(models)}


STAGE_FUNCTIONS: dict[str, Callable[[StageContext], tuple[str | None, dict[str, Any]]]] = {
    "validate": stage_validate,
    "train": stage_train,
    "tune": stage_tune,
    "evaluate": stage_evaluate,
}
