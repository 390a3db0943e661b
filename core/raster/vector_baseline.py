"""The map re-drawn from vectors for every sample, as l5kit does: the benchmark's baseline only.

It shares `draw_map` and `draw_agents` with the static-layer path (same shapes, same colours, same
matrix), so the two differ only in where the map pixels come from; bench/raster.py reports the speed
ratio and tests check that both put the road in the same place. Training and onboard use render_raster.
"""

from __future__ import annotations

import numpy as np

from core.raster.agents import AgentsAtTime
from core.raster.config import RasterConfig
from core.raster.drawing import MapPrimitives, draw_map
from core.raster.errors import RasterError
from core.raster.render import Raster, draw_agents
from core.raster.transforms import raster_from_world, raster_to_world_points


def render_vector_baseline(
    prims: MapPrimitives, agents: AgentsAtTime, target_index: int, config: RasterConfig
) -> Raster:
    """Like render_raster, with the map drawn directly at output_px from the shapes in view."""
    if not (0 <= target_index < len(agents.track_ids) and agents.valid[target_index, -1]):
        raise RasterError("target has no position at the current time", target_index=target_index)
    out = config.output_px
    world_to_raster = raster_from_world(agents.xy[target_index, -1], float(agents.heading[target_index, -1]), config)
    corners = raster_to_world_points(world_to_raster, np.array([[0, 0], [out, 0], [out, out], [0, out]], float))
    view_m = (*corners.min(axis=0), *corners.max(axis=0))
    image = np.zeros((out, out, 3), dtype=np.uint8)
    draw_map(image, prims, world_to_raster, config, line_scale=out / config.crop_px, view_m=view_m)
    draw_agents(image, agents, target_index, world_to_raster, config)
    return Raster(image=image, world_to_raster=world_to_raster)
