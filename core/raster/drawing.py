"""Map geometry prepared for drawing, and the one function that draws it.

The static layer (drawn once per area) and the vector baseline (drawn per sample, bench only) both call
`draw_map`, so they differ only in the matrix and the line scale, never in what is drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry

from core.maps.geometry import drop_repeated_points
from core.maps.model import LaneGraph
from core.raster.config import RasterConfig
from core.raster.errors import RasterError
from core.raster.transforms import opencv_matrix

# Fixed-point fraction bits for OpenCV drawing: 1/16 px, so a box or line sits where the float geometry
# says instead of snapping to whole pixels (a 224 px pixel is 0.18 m).
SHIFT = 4
_ONE = 1 << SHIFT
# Far outside any raster but well inside int32 once scaled by 2**SHIFT.
_CLIP_PX = 1.0e6


@dataclass(frozen=True, slots=True, eq=False)
class MapPrimitives:
    """World-frame shapes of one lane graph. Boxes are (N, 4) x_min, y_min, x_max, y_max for culling."""

    road: tuple[np.ndarray, ...]  # lane areas, (K, 2) rings
    junctions: tuple[np.ndarray, ...]
    crosswalks: tuple[np.ndarray, ...]
    boundaries: tuple[np.ndarray, ...]  # lane boundary polylines
    segments: np.ndarray  # (S, 2, 2) centreline segments
    segment_hue: np.ndarray  # (S,) uint8 OpenCV hue of each segment's map-frame heading
    road_boxes: np.ndarray
    junction_boxes: np.ndarray
    crosswalk_boxes: np.ndarray
    boundary_boxes: np.ndarray

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        boxes = [b for b in (self.road_boxes, self.junction_boxes, self.crosswalk_boxes, self.boundary_boxes)
                 if len(b)]
        if not boxes:
            raise RasterError("map has no geometry to draw")
        allb = np.concatenate(boxes)
        return (float(allb[:, 0].min()), float(allb[:, 1].min()), float(allb[:, 2].max()), float(allb[:, 3].max()))


def hue_of_heading(heading_rad: np.ndarray | float) -> np.ndarray:
    """OpenCV hue (0..179) of map-frame headings: east 0, north 45, west 90, south 135."""
    h = np.asarray(heading_rad, dtype=np.float64) % (2.0 * math.pi)
    return (np.round(h / (2.0 * math.pi) * 180.0).astype(np.int64) % 180).astype(np.uint8)


def hue_palette(config: RasterConfig) -> np.ndarray:
    """(180, 3) uint8 BGR colour of each hue at the configured saturation and value."""
    hsv = np.zeros((1, 180, 3), dtype=np.uint8)
    hsv[0, :, 0] = np.arange(180)
    hsv[0, :, 1] = config.centerline_saturation
    hsv[0, :, 2] = config.centerline_value
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[0]


def map_primitives(graph: LaneGraph) -> MapPrimitives:
    """Lane areas come from the boundaries where the map has both, else from the centreline buffered by
    half the lane width; the same rule gives the boundary lines."""
    road: list[np.ndarray] = []
    boundaries: list[np.ndarray] = []
    segments: list[np.ndarray] = []
    for lane in graph.lanes.values():
        centre = drop_repeated_points(np.asarray(lane.centerline, dtype=np.float64))
        if lane.left_boundary is not None and lane.right_boundary is not None:
            left = np.asarray(lane.left_boundary, dtype=np.float64)
            right = np.asarray(lane.right_boundary, dtype=np.float64)
            road.extend(_rings(Polygon(np.concatenate([left, right[::-1]]))))
            boundaries.extend([left, right])
        elif len(centre) >= 2:
            line = LineString(centre)
            road.extend(_rings(line.buffer(lane.width_m / 2.0, cap_style="flat")))
            for side in (1.0, -1.0):
                boundaries.extend(_lines(shapely.offset_curve(line, side * lane.width_m / 2.0)))
        if len(centre) >= 2:
            segments.append(np.stack([centre[:-1], centre[1:]], axis=1))
    seg = np.concatenate(segments) if segments else np.zeros((0, 2, 2))
    d = seg[:, 1] - seg[:, 0]
    junctions = [r for j in graph.junctions.values() for r in _rings(Polygon(j.polygon))]
    crosswalks = [r for c in graph.crosswalks.values() for r in _rings(Polygon(c.polygon))]
    return MapPrimitives(
        road=tuple(road), junctions=tuple(junctions), crosswalks=tuple(crosswalks),
        boundaries=tuple(boundaries), segments=seg,
        segment_hue=hue_of_heading(np.arctan2(d[:, 1], d[:, 0])),
        road_boxes=_boxes(road), junction_boxes=_boxes(junctions), crosswalk_boxes=_boxes(crosswalks),
        boundary_boxes=_boxes(boundaries),
    )


def draw_map(
    image: np.ndarray,
    prims: MapPrimitives,
    world_to_px: np.ndarray,
    config: RasterConfig,
    line_scale: float = 1.0,
    view_m: tuple[float, float, float, float] | None = None,
) -> None:
    """Draw road, junctions, crosswalks, boundaries, then centrelines, each over the previous.

    `line_scale` multiplies the configured line widths (which are in static-layer pixels); `view_m`
    (world box) skips shapes outside it.
    """
    m = opencv_matrix(world_to_px)
    # Lane areas overlap in junctions, and one fillPoly call fills overlaps of its polygons even-odd
    # (as holes), so every area gets its own call.
    for ring in _visible(prims.road, prims.road_boxes, view_m):
        cv2.fillPoly(image, [fixed_point(ring, m)], config.road_bgr, cv2.LINE_8, SHIFT)
    for ring in _visible(prims.junctions, prims.junction_boxes, view_m):
        cv2.fillPoly(image, [fixed_point(ring, m)], config.junction_bgr, cv2.LINE_8, SHIFT)
    for ring in _visible(prims.crosswalks, prims.crosswalk_boxes, view_m):
        cv2.fillPoly(image, [fixed_point(ring, m)], config.crosswalk_bgr, cv2.LINE_8, SHIFT)
    lines = [fixed_point(line, m) for line in _visible(prims.boundaries, prims.boundary_boxes, view_m)]
    if lines:
        cv2.polylines(image, lines, False, config.boundary_bgr, _width(config.boundary_px, line_scale),
                      cv2.LINE_8, SHIFT)
    seg, hue = prims.segments, prims.segment_hue
    if view_m is not None and len(seg):
        keep = _meets(np.concatenate([seg.min(axis=1), seg.max(axis=1)], axis=1), view_m)
        seg, hue = seg[keep], hue[keep]
    if not len(seg):
        return
    # Polylines are stroked one by one (no even-odd), so all segments of one hue go in one call.
    fixed = fixed_point(seg, m)
    order = np.argsort(hue, kind="stable")
    fixed, hue = fixed[order], hue[order]
    starts = np.flatnonzero(np.r_[True, hue[1:] != hue[:-1]])
    palette = hue_palette(config)
    width = _width(config.centerline_px, line_scale)
    for a, b in zip(starts, np.r_[starts[1:], len(hue)], strict=True):
        cv2.polylines(image, fixed[a:b], False, tuple(int(c) for c in palette[hue[a]]), width, cv2.LINE_8, SHIFT)


def fixed_point(points: np.ndarray, opencv_m: np.ndarray) -> np.ndarray:
    """World points (..., 2) -> int32 OpenCV pixel coordinates with SHIFT fraction bits."""
    uv = points @ opencv_m[:2, :2].T + opencv_m[:2, 2]
    return np.round(np.clip(uv, -_CLIP_PX, _CLIP_PX) * _ONE).astype(np.int32)



def _width(px: int, scale: float) -> int:
    return max(1, round(px * scale))


def _visible(shapes: tuple[np.ndarray, ...], boxes: np.ndarray, view_m: tuple[float, float, float, float] | None):
    if view_m is None or not len(shapes):
        return shapes
    return [shapes[i] for i in np.flatnonzero(_meets(boxes, view_m))]


def _meets(boxes: np.ndarray, view_m: tuple[float, float, float, float]) -> np.ndarray:
    """(N,) the box (x_min, y_min, x_max, y_max) intersects the view box."""
    return ((boxes[:, 2] >= view_m[0]) & (boxes[:, 0] <= view_m[2])
            & (boxes[:, 3] >= view_m[1]) & (boxes[:, 1] <= view_m[3]))


def _rings(geom: BaseGeometry) -> list[np.ndarray]:
    """Exterior rings of a polygonal geometry, repaired first: boundaries that cross at a tight curve
    make a bow-tie, which fillPoly would fill even-odd, leaving a hole in the road."""
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
    parts = getattr(geom, "geoms", [geom])
    rings = []
    for part in parts:
        if isinstance(part, Polygon) and not part.is_empty:
            rings.append(np.asarray(part.exterior.coords, dtype=np.float64))
        elif hasattr(part, "geoms"):
            rings.extend(_rings(part))
    return rings


def _lines(geom: BaseGeometry) -> list[np.ndarray]:
    parts = getattr(geom, "geoms", [geom])
    return [np.asarray(p.coords, dtype=np.float64) for p in parts if not p.is_empty and len(p.coords) >= 2]


def _boxes(shapes: list[np.ndarray]) -> np.ndarray:
    if not shapes:
        return np.zeros((0, 4))
    return np.array([[s[:, 0].min(), s[:, 1].min(), s[:, 0].max(), s[:, 1].max()] for s in shapes])
