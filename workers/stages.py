"""Stage bodies: load by id, call core, store content-addressed results. Each stage first looks for
its finished output (same inputs + config hash) so a redelivered or retried task reuses finished work."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from core import __version__ as code_version
from core.errors import ConfigError
from core.features.annotate import annotate_tracks
from core.features.history import extract_history
from core.features.pedestrian import extract_pedestrian_neighbourhood
from core.features.table import FeatureTable
from core.labels import annotate_with_features
from core.logs.contract import DriveLog, Topics
from core.logs.reader import read_log
from core.logs.tracks import tracks_from_log
from core.maps.index import MapIndex
from core.maps.json_format import parse_lane_graph_json
from core.maps.model import LaneGraph
from core.pipeline.config import PER_LOG_STAGE_NAMES, JobConfig, config_from_dict, config_hash
from storage import repositories as repo
from storage.blobs import BlobStore
from storage.db import session_scope
from storage.feature_store import FeatureStore
from storage.models import MapVersion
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


def _drive_log(ctx: StageContext, log: LogRef) -> DriveLog:
    with ctx.blobs.local_copy(log.blob_key) as path:
        return read_log(path, Topics(**log.topics))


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
class AreaMap:
    sha256: str
    graph: LaneGraph
    index: MapIndex


@lru_cache(maxsize=4)
def _load_map(blob_key: str, sha256: str, blobs: BlobStore) -> AreaMap:
    # Building the spatial index is the costly part; a worker keeps the few maps it is working on.
    graph = parse_lane_graph_json(blobs.get_bytes(blob_key))
    return AreaMap(sha256, graph, MapIndex(graph))


def area_map(ctx: StageContext) -> AreaMap | None:
    """The map version the job was created with, or None when the area had no map then."""
    map_id = ctx.spec.get("map_version_id")
    if not map_id:
        return None
    with session_scope() as s:
        row = s.get(MapVersion, map_id)
        if row is None:
            raise ConfigError("the job's map version no longer exists", job=ctx.job_id, map_version=map_id)
        key, sha = row.blob_key, row.sha256
    return _load_map(key, sha, ctx.blobs)


def _hash_scene(ctx: StageContext, log: LogRef, amap: AreaMap) -> str:
    return config_hash("scene", code_version, ctx.cfg.as_dict()["labels"], amap.sha256, log.topics)


@dataclass(frozen=True, slots=True)
class PerLogStage:
    """A stage that computes feature-store tables per log; it fans out as one task per log."""

    outputs: Callable[[StageContext, LogRef], dict[str, str]]  # sub-key → config hash
    build: Callable[[StageContext, str, DriveLog], dict[str, FeatureTable]]
    counter: str


def _annotate_outputs(ctx: StageContext, log: LogRef) -> dict[str, str]:
    out = {"labels": _hash_annotate(ctx, log)}
    amap = area_map(ctx)
    if amap is not None:
        h = _hash_scene(ctx, log, amap)
        out.update({"scene": h, "lane_sequence": h, "junction": h})
    return out


def _annotate_build(ctx: StageContext, road_test_id: str, drive_log: DriveLog) -> dict[str, FeatureTable]:
    tables: dict[str, FeatureTable] = {
        "labels": annotate_tracks(road_test_id, tracks_from_log(drive_log), ctx.cfg.annotate)}
    amap = area_map(ctx)
    if amap is not None:
        # Labels and the lane-sequence / exit features share their candidates: one pass makes all three.
        result = annotate_with_features(road_test_id, drive_log, amap.graph, amap.index, ctx.cfg.labels)
        tables.update({"scene": result.labels, "lane_sequence": result.lane_features,
                       "junction": result.exit_features})
    return tables


def _hash_pedestrian(ctx: StageContext, log: LogRef) -> str:
    return config_hash("pedestrian", code_version, ctx.cfg.as_dict()["pedestrian"], log.topics)


def _extract_build(ctx: StageContext, road_test_id: str, drive_log: DriveLog) -> dict[str, FeatureTable]:
    tracks = tracks_from_log(drive_log)
    return {"history": extract_history(road_test_id, tracks, ctx.cfg.history),
            "pedestrian": extract_pedestrian_neighbourhood(road_test_id, tracks, ctx.cfg.pedestrian)}


PER_LOG_STAGES: dict[str, PerLogStage] = {
    "annotate": PerLogStage(_annotate_outputs, _annotate_build, "samples_annotated"),
    "extract": PerLogStage(
        lambda ctx, log: {"history": _hash_history(ctx, log), "pedestrian": _hash_pedestrian(ctx, log)},
        lambda ctx, rid, drive_log: _extract_build(ctx, rid, drive_log),
        "samples_extracted"),
}
assert tuple(PER_LOG_STAGES) == PER_LOG_STAGE_NAMES  # the API plans parts by the names alone


def run_log_part(ctx: StageContext, stage: str, log_id: str) -> tuple[int, bool]:
    """One log's tables of a per-log stage; returns (samples, reused). Finished tables are reused."""
    spec = PER_LOG_STAGES[stage]
    log = next((r for r in ctx.all_logs if r.id == log_id), None)
    if log is None:
        raise ConfigError("log is not part of the job", job=ctx.job_id, log=log_id)
    outputs = spec.outputs(ctx, log)
    first, first_hash = next(iter(outputs.items()))
    if all(ctx.features.has(sub, log.sha256, h) for sub, h in outputs.items()):
        return len(ctx.features.get(first, log.sha256, first_hash)), True
    tables = spec.build(ctx, log.road_test_id, _drive_log(ctx, log))
    for sub, h in outputs.items():
        ctx.features.put(sub, log.sha256, h, tables[sub])
    return len(tables[first]), False


def scene_tables(ctx: StageContext) -> list[FeatureTable] | None:
    """The scene-label tables of every log of the job, or None when the job has no map."""
    amap = area_map(ctx)
    if amap is None:
        return None
    return [ctx.features.get("scene", log.sha256, _hash_scene(ctx, log, amap)) for log in ctx.all_logs]


STAGE_FUNCTIONS: dict[str, Callable[[StageContext], tuple[str | None, dict[str, Any]]]] = {
    "validate": stage_validate,
}
