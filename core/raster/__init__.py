"""Semantic-map rasters (Apollo's semantic map): a static map layer drawn once per area, cropped heading
up around each target, with the agents and their fading history drawn on top. One implementation for
training and the onboard runtime."""

from core.raster.agents import AgentsAtTime, agents_from_tracks
from core.raster.config import RasterConfig
from core.raster.errors import RasterError, StaticLayerCorrupt, StaticLayerTooLarge
from core.raster.render import Raster, render_raster
from core.raster.static_layer import StaticLayer, render_static_layer, static_layer_key
from core.raster.transforms import raster_to_world_points, world_to_raster_points

__all__ = [
    "AgentsAtTime",
    "Raster",
    "RasterConfig",
    "RasterError",
    "StaticLayer",
    "StaticLayerCorrupt",
    "StaticLayerTooLarge",
    "agents_from_tracks",
    "raster_to_world_points",
    "render_raster",
    "render_static_layer",
    "static_layer_key",
    "world_to_raster_points",
]
