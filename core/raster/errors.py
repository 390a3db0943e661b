"""Typed errors of the rasterizer."""

from __future__ import annotations

from core.errors import FleetcastError


class RasterError(FleetcastError):
    """A raster cannot be rendered from these inputs (bad target, mismatched layer or agents)."""

    kind = "raster_error"


class StaticLayerTooLarge(RasterError):
    """The area's static layer would exceed RasterConfig.max_layer_px; render it in tiles instead."""

    kind = "static_layer_too_large"


class StaticLayerCorrupt(RasterError):
    """Bytes handed to StaticLayer.from_bytes are not a static layer this code wrote."""

    kind = "static_layer_corrupt"
