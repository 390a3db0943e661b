"""Polyline helpers shared by the map importers and the map index (metres, map frame)."""

from __future__ import annotations

import numpy as np

# Relative arclength fractions closer than this are one sample: both bounds of a straight lane often have
# vertices at (numerically) the same fractions, and two samples there would add a near-zero segment.
_FRACTION_EPS = 1e-9


def drop_repeated_points(points: np.ndarray) -> np.ndarray:
    """Remove consecutive duplicates; zero-length segments have no heading."""
    if len(points) < 2:
        return points
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.any(np.diff(points, axis=0) != 0.0, axis=1)
    return points[keep]


def cumulative_arclength(points: np.ndarray) -> np.ndarray:
    """(N,) arclength from the first point to each point."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def arclength_fractions(points: np.ndarray) -> np.ndarray:
    """(N,) arclength of each vertex divided by the total; uniform if the polyline has no length."""
    s = cumulative_arclength(points)
    if s[-1] <= 0.0:
        return np.linspace(0.0, 1.0, len(points))
    return s / s[-1]


def interpolate_at_fractions(points: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Points at the given fractions (0..1) of the polyline's arclength."""
    own = arclength_fractions(points)
    return np.column_stack([np.interp(fractions, own, points[:, 0]), np.interp(fractions, own, points[:, 1])])


def resample_pair_by_arclength(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both bounds evaluated at the union of their vertices' arclength fractions.

    The union keeps every corner of either bound, so the midline does not cut corners that a fixed
    sample count would miss.
    """
    left = drop_repeated_points(left)
    right = drop_repeated_points(right)
    fractions = np.unique(np.concatenate([arclength_fractions(left), arclength_fractions(right)]))
    keep = np.ones(len(fractions), dtype=bool)
    keep[1:] = np.diff(fractions) > _FRACTION_EPS
    fractions = fractions[keep]
    fractions[-1] = 1.0
    return interpolate_at_fractions(left, fractions), interpolate_at_fractions(right, fractions)


def midline_and_width(
    left: np.ndarray, right: np.ndarray, pointwise: bool = False
) -> tuple[np.ndarray, float]:
    """Centerline between two bounds and the mean bound separation (the lane width) in metres.

    `pointwise` pairs the i-th points of both bounds, as CommonRoad defines a lanelet's center vertices;
    it needs bounds with equal point counts. Otherwise both bounds are resampled to one arclength
    parameterisation first.
    """
    if pointwise and len(left) == len(right):
        a, b = left, right
    else:
        a, b = resample_pair_by_arclength(left, right)
    center = 0.5 * (a + b)
    width_m = float(np.mean(np.linalg.norm(a - b, axis=1)))
    return center, width_m


def signed_side(line: np.ndarray, point: np.ndarray) -> float:
    """Positive where `point` lies left of the polyline (in its direction), negative right, by the
    closest segment."""
    a = line[:-1]
    d = np.diff(line, axis=0)
    seg_len2 = np.einsum("ij,ij->i", d, d)
    seg_len2[seg_len2 == 0.0] = 1.0
    t = np.clip(np.einsum("ij,ij->i", point - a, d) / seg_len2, 0.0, 1.0)
    closest = a + t[:, None] * d
    i = int(np.argmin(np.linalg.norm(point - closest, axis=1)))
    rel = point - a[i]
    return float(d[i, 0] * rel[1] - d[i, 1] * rel[0])
