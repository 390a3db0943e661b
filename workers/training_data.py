"""A job's training or evaluation rows, joined from the feature store: history, labels, the map-based
sub-keys and scene labels where the logs have a map, each log's map, and the raster source for the
semantic map. A base job's rows come from several areas, each log read on its own area's map."""

from __future__ import annotations

from core.logs.tracks import tracks_from_log
from core.models.base import PredictionModel, TrainingData
from core.pipeline import steps
from core.raster import RasterConfig
from core.raster.source import SceneRasterSource
from storage.raster_cache import static_layer
from workers.context import AreaMap, LogRef, StageContext

# The rasters of training and the static layer the bundle carries (workers/package.py): one config.
RASTER_CONFIG = RasterConfig()


def job_rows(ctx: StageContext, logs: list[LogRef], training: bool,
             models: dict[str, PredictionModel] | None = None) -> TrainingData:
    fs = ctx.features
    hashes = [ctx.feature_hashes(log) for log in logs]

    def tables(sub: str) -> list:
        return [fs.get(sub, log.sha256, h[sub]) for log, h in zip(logs, hashes, strict=True)]

    maps = [ctx.map_for(log) for log in logs]
    extra = {"pedestrian": tables("pedestrian")}
    scenes = None
    # The map sub-keys join onto every row, so only where every log has them.
    if maps and all(m is not None for m in maps):
        for sub in ("junction", "lane_sequence"):
            extra[sub] = tables(sub)
        scenes = [fs.get_labels("scene", log.sha256, h["scene"]) for log, h in zip(logs, hashes, strict=True)]
    data, _ = steps.windows_for(tables("history"), tables("labels"), ctx.cfg, extra=extra, scenes=scenes,
                                training=training)
    data.lane_graphs = [None if m is None else m.graph for m in maps]
    amap = ctx.area_map()
    # One raster source draws one map: the semantic-map models train where every log is on the job's.
    one_map = amap is not None and all(m is not None and m.sha256 == amap.sha256 for m in maps)
    if one_map and any("semantic_map" in m.consumes for m in (models or {}).values()):
        data.rasters = _raster_source(ctx, logs, amap)
    return data


def _raster_source(ctx: StageContext, logs: list[LogRef], amap: AreaMap) -> SceneRasterSource:
    config = RASTER_CONFIG
    layer = static_layer(ctx.blobs, amap.sha256, amap.graph, config)
    # The logs' tracks, so each row's frame can be rendered up to its own timestamp.
    tracks = [tracks_from_log(ctx.drive_log(log)) for log in logs]
    return SceneRasterSource(layer, config, tracks)
