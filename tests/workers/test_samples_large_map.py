"""An area whose map is larger than one static layer (road sections tiled side by side) still gets its
evaluation's sample plots: drawn without the map picture, the document saying so."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from core.maps.index import MapIndex
from core.maps.model import Lane, LaneGraph
from core.models.registry import model_class
from core.pipeline.config import JobConfig
from core.raster.errors import StaticLayerTooLarge
from core.raster.static_layer import render_static_layer
from storage.blobs import LocalBlobStore
from tests.core.models.neural_data import arc_rows
from workers import model_stages
from workers.context import AreaMap
from workers.training_data import RASTER_CONFIG


def test_samples_of_a_map_too_large_for_one_layer_are_drawn_without_the_picture(tmp_path):
    # Two lanes 3 km apart each way: one layer over both would be 30,000 px square at 0.1 m per pixel.
    graph = LaneGraph({"a": Lane("a", np.array([[0.0, 0.0], [100.0, 0.0]]), 3.5),
                       "b": Lane("b", np.array([[3_000.0, 3_000.0], [3_100.0, 3_000.0]]), 3.5)})
    with pytest.raises(StaticLayerTooLarge):
        render_static_layer(graph, RASTER_CONFIG)
    ctx = SimpleNamespace(cfg=JobConfig(), blobs=LocalBlobStore(tmp_path),
                          area_map=lambda: AreaMap("f" * 64, graph, MapIndex(graph)))
    models = {"constant_velocity": model_class("constant_velocity").from_overrides({})}
    doc = model_stages._samples(ctx, models, {}, arc_rows(n=64, future=40), lambda: [])
    assert doc["samples"] and "raster" in doc["missing"]
    assert all(s["raster_png"] is None and s["predictions"] for s in doc["samples"])
