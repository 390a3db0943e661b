"""The static map layer: the whole area drawn once at the raster resolution, then only cropped per sample.

Drawing the map costs milliseconds per sample; one affine warp of a pre-drawn layer costs a fraction of
one (bench/raster.py). A layer is a plain image plus its world -> layer matrix, serialisable so a worker
can keep it in the blob store under `static_layer_key` and the onboard runtime can ship it with the map.

Memory: 3 bytes per pixel, (width_m / resolution) x (height_m / resolution). Measured on the NGSIM maps
(bench/raster.py): USA_Lanker-2 is 141 m x 215 m, 1408 x 2148 px, 9.1 MB in memory and 0.17 MB as
bytes; the largest US-101 section 262 m x 237 m, 18.6 MB. A city-sized area is refused above
RasterConfig.max_layer_px; render tiles with `bounds_m` instead.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import struct
from dataclasses import dataclass

import cv2
import numpy as np

from core.errors import ConfigError
from core.maps.model import LaneGraph
from core.raster.config import RasterConfig
from core.raster.drawing import MapPrimitives, draw_map, map_primitives
from core.raster.errors import StaticLayerCorrupt, StaticLayerTooLarge
from core.raster.transforms import layer_from_world

# Bump when drawing code changes pixels for an unchanged config: cached layers are then re-rendered
# because their key changes.
LAYER_FORMAT = 1
_MAGIC = b"FCSTATICLAYER\x00"
_HEADER_LEN = struct.Struct(">I")
_SHA256 = re.compile(r"[0-9a-f]{64}")


@dataclass(frozen=True, slots=True, eq=False)
class StaticLayer:
    image: np.ndarray  # (H, W, 3) uint8 BGR, north up
    world_to_layer: np.ndarray  # (3, 3) float64, world metres -> layer pixels (core.raster.transforms)
    config_digest: str  # RasterConfig.static_digest() of the config it was drawn with

    @property
    def nbytes(self) -> int:
        return int(self.image.nbytes)

    def to_bytes(self) -> bytes:
        """Magic, a JSON header (matrix as exact float reprs), then the image as lossless PNG."""
        ok, png = cv2.imencode(".png", self.image, [cv2.IMWRITE_PNG_COMPRESSION, 3])
        if not ok:
            raise StaticLayerCorrupt("could not encode the static layer as PNG", shape=self.image.shape)
        header = json.dumps({
            "format": LAYER_FORMAT,
            "shape": list(self.image.shape),
            "world_to_layer": self.world_to_layer.tolist(),
            "config_digest": self.config_digest,
        }).encode()
        return _MAGIC + _HEADER_LEN.pack(len(header)) + header + png.tobytes()

    @classmethod
    def from_bytes(cls, data: bytes) -> StaticLayer:
        if not data.startswith(_MAGIC) or len(data) < len(_MAGIC) + _HEADER_LEN.size:
            raise StaticLayerCorrupt("not a static layer (bad magic)")
        start = len(_MAGIC) + _HEADER_LEN.size
        (n,) = _HEADER_LEN.unpack_from(data, len(_MAGIC))
        try:
            header = json.loads(data[start:start + n])
            fmt, shape = header["format"], tuple(header["shape"])
            matrix = np.array(header["world_to_layer"], dtype=np.float64)
            digest = str(header["config_digest"])
        except (ValueError, KeyError, TypeError) as exc:
            raise StaticLayerCorrupt(f"bad static layer header: {exc}") from None
        if fmt != LAYER_FORMAT:
            raise StaticLayerCorrupt("static layer format not supported", format=fmt, supported=LAYER_FORMAT)
        if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
            raise StaticLayerCorrupt("static layer matrix must be 3 x 3 and finite")
        image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8, offset=start + n), cv2.IMREAD_COLOR)
        if image is None or image.shape != shape:
            raise StaticLayerCorrupt("static layer image does not decode to its recorded shape", shape=shape)
        return cls(image=image, world_to_layer=matrix, config_digest=digest)


def static_layer_key(map_sha256: str, config: RasterConfig) -> str:
    """Stable cache key (hex sha256) of the layer for a map (sha256 of its map.json) and config.

    Only the fields the layer depends on enter it, so changing e.g. the output size reuses the layer.
    """
    if not isinstance(map_sha256, str) or not _SHA256.fullmatch(map_sha256):
        raise ConfigError("map_sha256 must be 64 lowercase hex digits", key="map_sha256")
    doc = {"format": LAYER_FORMAT, "map_sha256": map_sha256, "config": config.static_digest()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def layer_shape(bounds_m: tuple[float, float, float, float], config: RasterConfig) -> tuple[int, int]:
    """(rows, columns) of a layer covering `bounds_m` on the resolution grid."""
    ix0, iy0, ix1, iy1 = _grid(bounds_m, config.resolution_m_per_px)
    return iy1 - iy0, ix1 - ix0


def render_static_layer(
    graph: LaneGraph | MapPrimitives,
    config: RasterConfig,
    bounds_m: tuple[float, float, float, float] | None = None,
) -> StaticLayer:
    """Draw the map over `bounds_m` (x_min, y_min, x_max, y_max; default: all of it plus the margin).

    Bounds snap outwards to multiples of the resolution, so tiles of one area share a pixel grid.
    Crops reaching past the layer's edge see black there, as off-map.
    """
    prims = graph if isinstance(graph, MapPrimitives) else map_primitives(graph)
    if bounds_m is None:
        x0, y0, x1, y1 = prims.bounds_m
        g = config.layer_margin_m
        bounds_m = (x0 - g, y0 - g, x1 + g, y1 + g)
    x0, y0, x1, y1 = (float(v) for v in bounds_m)
    if not (all(math.isfinite(v) for v in (x0, y0, x1, y1)) and x0 < x1 and y0 < y1):
        raise ConfigError("bounds_m must be finite with x_min < x_max and y_min < y_max", bounds_m=bounds_m)
    rows, cols = layer_shape((x0, y0, x1, y1), config)
    if rows * cols > config.max_layer_px:
        raise StaticLayerTooLarge(
            f"static layer of {cols} x {rows} px ({rows * cols * 3 / 1e6:.0f} MB) exceeds max_layer_px; "
            "render tiles with bounds_m around the region of interest, or raise max_layer_px",
            width_px=cols, height_px=rows, max_layer_px=config.max_layer_px,
        )
    r = config.resolution_m_per_px
    ix0, _, _, iy1 = _grid((x0, y0, x1, y1), r)
    matrix = layer_from_world(ix0 * r, iy1 * r, r)
    image = np.zeros((rows, cols, 3), dtype=np.uint8)
    draw_map(image, prims, matrix, config, view_m=(x0, y0, x1, y1))
    return StaticLayer(image=image, world_to_layer=matrix, config_digest=config.static_digest())


def _grid(bounds_m: tuple[float, float, float, float], r: float) -> tuple[int, int, int, int]:
    """Bounds as whole pixel indices on the global grid (pixel i spans [i r, (i + 1) r))."""
    x0, y0, x1, y1 = bounds_m
    # The small slack keeps a bound that is already on the grid (up to float error) where it is.
    return (math.floor(x0 / r + 1e-9), math.floor(y0 / r + 1e-9),
            math.ceil(x1 / r - 1e-9), math.ceil(y1 / r - 1e-9))
