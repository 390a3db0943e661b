"""The picture behind a sample prediction: the target's semantic-map raster from the one rasterizer
(core.raster.render_raster), at a wider crop, PNG-encoded, with the world -> pixel matrix that puts
trajectories onto it. Without a map there is no picture, but the same heading-up frame is kept, so
every sample is drawn the same way."""

from __future__ import annotations

import base64
from dataclasses import dataclass

import cv2
import numpy as np

from core.models.base import TrainingData
from core.raster.config import RasterConfig
from core.raster.errors import RasterError
from core.raster.render import render_raster
from core.raster.source import SceneRasterSource
from core.raster.transforms import raster_from_world


@dataclass(frozen=True, slots=True)
class SampleView:
    png_base64: str | None  # the raster (RGB PNG), or None without a map
    world_to_raster: np.ndarray  # (3, 3) world metres -> continuous pixel (column, row)


def views(rasters: SceneRasterSource | None, data: TrainingData, config: RasterConfig) -> list[SampleView]:
    """One view per row of `data` (rows need keys and, with rasters, log_index)."""
    hist = data.features["history"]
    out = []
    for k in range(len(data)):
        if rasters is None:
            matrix = raster_from_world(hist["history_xy"][k, -1], float(hist["heading"][k]), config)
            out.append(SampleView(None, matrix))
            continue
        agents = rasters.frame(int(data.log_index[k]), int(data.keys["timestamp_ns"][k]))
        raster = render_raster(rasters.static, agents, agents.index(str(data.keys["obstacle_id"][k])), config)
        # Default PNG settings: the same pixels always encode to the same bytes, so the document is stable.
        ok, png = cv2.imencode(".png", raster.image)  # OpenCV takes BGR and writes an RGB PNG
        if not ok:
            raise RasterError("could not PNG-encode a sample raster", shape=list(raster.image.shape))
        out.append(SampleView(base64.b64encode(png.tobytes()).decode("ascii"), raster.world_to_raster))
    return out
