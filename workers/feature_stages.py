"""The validate stage and the per-log feature stages (annotate, extract). A per-log stage fans out as
one task per log; each finds its finished tables (same log + config hash) and reuses them."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from core.errors import ConfigError
from core.features.annotate import annotate_tracks
from core.features.history import extract_history
from core.features.pedestrian import extract_pedestrian_neighbourhood
from core.features.table import FeatureTable
from core.labels import MAP_SUB_KEYS, annotate_with_features
from core.logs.contract import DriveLog
from core.logs.tracks import tracks_from_log
from storage import repositories as repo
from storage.db import session_scope
from workers.context import LogRef, StageContext


def validate(ctx: StageContext) -> tuple[str | None, dict[str, Any]]:
    with session_scope() as s:
        rows = repo.logs_by_ids(s, [log.id for log in ctx.all_logs])
        held_out = set(ctx.spec.eval_log_ids)
        for log in ctx.all_logs:
            row = rows[log.id]
            # A base job's training logs of other areas are named in its spec; every other log is this area's.
            base = log.id in ctx.spec.base_logs and log.id not in held_out
            if row.area_id != ctx.area_id and not (base and row.area_id in ctx.spec.base_area_ids):
                raise ConfigError("log belongs to another area", log=log.id)
            if row.status != "valid":
                detail = f": {row.reason}" if row.reason else ""
                raise ConfigError(f"log is {row.status}, not valid{detail}", log=log.id)
    return None, {"train_logs": len(ctx.train_logs), "eval_logs": len(ctx.eval_logs)}


def _log_tables(ctx: StageContext, log: LogRef, sub_keys: tuple[str, ...],
                build: Callable[[StageContext, LogRef, DriveLog], dict[str, FeatureTable]]) -> tuple[int, bool]:
    """One log's tables of a per-log stage; returns (samples, reused). Finished tables are reused."""
    hashes = ctx.feature_hashes(log)
    outputs = {sub: hashes[sub] for sub in sub_keys if sub in hashes}
    first, first_hash = next(iter(outputs.items()))
    if all(ctx.features.has(sub, log.sha256, h) for sub, h in outputs.items()):
        return len(ctx.features.get(first, log.sha256, first_hash)), True
    tables = build(ctx, log, ctx.drive_log(log))
    for sub, h in outputs.items():
        ctx.features.put(sub, log.sha256, h, tables[sub])
    return len(tables[first]), False


def _annotate_build(ctx: StageContext, log: LogRef, drive_log: DriveLog) -> dict[str, FeatureTable]:
    tables: dict[str, FeatureTable] = {
        "labels": annotate_tracks(log.road_test_id, tracks_from_log(drive_log), ctx.cfg.annotate)}
    amap = ctx.map_for(log)  # a base log's own area's map
    if amap is not None:
        # Labels and the lane-sequence / exit features share their candidates: one pass makes all three.
        result = annotate_with_features(log.road_test_id, drive_log, amap.graph, amap.index, ctx.cfg.labels)
        tables.update({"scene": result.labels, "lane_sequence": result.lane_features,
                       "junction": result.exit_features})
    return tables


def annotate_log(ctx: StageContext, log: LogRef) -> tuple[int, bool]:
    """Future-trajectory labels; with the log's map also scene labels and the lane-sequence and exit features."""
    return _log_tables(ctx, log, ("labels", *MAP_SUB_KEYS), _annotate_build)


def _extract_build(ctx: StageContext, log: LogRef, drive_log: DriveLog) -> dict[str, FeatureTable]:
    tracks = tracks_from_log(drive_log)
    return {"history": extract_history(log.road_test_id, tracks, ctx.cfg.history),
            "pedestrian": extract_pedestrian_neighbourhood(log.road_test_id, tracks, ctx.cfg.pedestrian)}


def extract_log(ctx: StageContext, log: LogRef) -> tuple[int, bool]:
    """History features of every obstacle, and the pedestrians' neighbourhoods."""
    return _log_tables(ctx, log, ("history", "pedestrian"), _extract_build)


def scene_tables(ctx: StageContext) -> list[FeatureTable] | None:
    """The scene-label tables of every log of the job read on a map (a base log on its own area's), or
    None when the job has no map."""
    if ctx.area_map() is None:
        return None
    return [ctx.features.get("scene", log.sha256, ctx.feature_hashes(log)["scene"]) for log in ctx.all_logs
            if ctx.map_for(log) is not None]
