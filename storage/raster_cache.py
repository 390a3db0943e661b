"""The rasterizer's static map layer, rendered once per (map version, raster config) and cached in the
blob store, so that every worker and data loader crops the same pixels instead of re-drawing the map."""

from __future__ import annotations

from core.maps.model import LaneGraph
from core.raster import RasterConfig, StaticLayer, render_static_layer, static_layer_key
from storage import artifact_keys
from storage.blobs import BlobStore


def static_layer(blobs: BlobStore, map_sha256: str, graph: LaneGraph, config: RasterConfig) -> StaticLayer:
    key = artifact_keys.static_layer_blob(map_sha256, static_layer_key(map_sha256, config))
    if blobs.exists(key):
        return StaticLayer.from_bytes(blobs.get_bytes(key))
    layer = render_static_layer(graph, config)
    blobs.put_bytes(key, layer.to_bytes())  # atomic: a racing twin writes the same bytes
    return layer
