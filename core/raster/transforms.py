"""The affine frames of the rasterizer: map (world) metres, static-layer pixels and raster pixels.

Pixel coordinates are continuous (u, v) = (column, row) with the image covering [0, W] x [0, H]: pixel
(row r, column c) is the unit square from (c, r) to (c + 1, r + 1), so `floor` of a point's (v, u) is the
pixel it falls in and the image centre is exactly (W / 2, H / 2). OpenCV draws and warps with pixel
*centres* at integers; `opencv_matrix` converts, and it is the only place that half pixel appears.

All matrices are 3 x 3 float64 acting on column vectors (x, y, 1).
"""

from __future__ import annotations

import math

import numpy as np

from core.raster.config import RasterConfig

_TO_OPENCV = np.array([[1.0, 0.0, -0.5], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]])


def raster_from_world(xy: np.ndarray, heading_rad: float, config: RasterConfig) -> np.ndarray:
    """World metres -> output-raster pixels for a target at `xy` heading `heading_rad` (map frame).

    Heading up: the target's heading points to the top of the image and its left to the image's left.
    The target lands at column output_px / 2 and row ahead_m / extent_m * output_px.
    """
    px_per_m = config.output_px / config.extent_m
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    x0, y0 = float(xy[0]), float(xy[1])
    cu = config.output_px / 2.0
    cv = config.ahead_m / config.extent_m * config.output_px
    # Along-heading offset a = c dx + s dy runs up the image (v decreases); the leftward offset
    # b = -s dx + c dy runs to the image's left (u decreases). The y flip makes the determinant negative.
    return np.array([
        [px_per_m * s, -px_per_m * c, cu - px_per_m * (s * x0 - c * y0)],
        [-px_per_m * c, -px_per_m * s, cv + px_per_m * (c * x0 + s * y0)],
        [0.0, 0.0, 1.0],
    ])


def layer_from_world(x_min_m: float, y_max_m: float, resolution_m_per_px: float) -> np.ndarray:
    """World metres -> static-layer pixels: north up, the layer's top-left corner at (x_min, y_max)."""
    k = 1.0 / resolution_m_per_px
    return np.array([[k, 0.0, -k * x_min_m], [0.0, -k, k * y_max_m], [0.0, 0.0, 1.0]])


def opencv_matrix(matrix: np.ndarray) -> np.ndarray:
    """The same map into OpenCV's pixel-centre coordinates (for warpAffine, fillPoly, polylines)."""
    return _TO_OPENCV @ matrix


def world_to_raster_points(matrix: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Apply a world -> pixel matrix to points (..., 2); returns continuous (u, v) of the same shape."""
    pts = np.asarray(xy, dtype=np.float64)
    return pts @ matrix[:2, :2].T + matrix[:2, 2]


def raster_to_world_points(matrix: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """The inverse of world_to_raster_points for the same world -> pixel `matrix`."""
    return world_to_raster_points(np.linalg.inv(matrix), uv)
