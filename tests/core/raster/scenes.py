"""Small hand-built maps and frames for the raster tests: every expected pixel follows from the geometry."""

from __future__ import annotations

import math

import numpy as np

from core.maps.model import Lane, LaneGraph
from core.raster import AgentsAtTime, RasterConfig

NORTH = math.pi / 2


def straight_lane_graph(heading_rad: float, length_m: float = 200.0, width_m: float = 3.5) -> LaneGraph:
    """One straight lane through the origin, `heading_rad` in the map frame, no boundaries (so the road
    is the centreline buffered by half the width)."""
    d = np.array([math.cos(heading_rad), math.sin(heading_rad)])
    centre = np.outer(np.linspace(-length_m / 2, length_m / 2, 21), d)
    return LaneGraph(lanes={"l": Lane(id="l", centerline=centre, width_m=width_m)})


def agents(
    xy: list[list[tuple[float, float]]],
    heading: float | list[float] = NORTH,
    size: tuple[float, float] = (4.0, 2.0),
    step_s: float = 0.1,
) -> AgentsAtTime:
    """Agents with the given (H, 2) histories (oldest first), all samples valid, one heading each."""
    a = len(xy)
    arr = np.array(xy, dtype=np.float64).reshape(a, -1, 2)
    h = arr.shape[1]
    headings = np.broadcast_to(np.asarray(heading, dtype=np.float64).reshape(-1, 1), (a, h)).copy()
    return AgentsAtTime(
        track_ids=tuple(f"a{i:02d}" for i in range(a)), xy=arr, heading=headings,
        valid=np.ones((a, h), dtype=bool), length=np.full(a, size[0]), width=np.full(a, size[1]),
        types=np.zeros(a, dtype=np.int8), step_s=step_s,
    )


def parked(points: list[tuple[float, float]], config: RasterConfig, **kw) -> AgentsAtTime:
    """Agents standing still at `points` for the whole history."""
    return agents([[p] * config.history_steps for p in points], **kw)


def moving_north(x: float, y_now: float, speed_mps: float, config: RasterConfig) -> list[tuple[float, float]]:
    """History (oldest first) of an agent at (x, y_now) that drove north at `speed_mps`."""
    ages = np.arange(config.history_steps - 1, -1, -1) * config.step_s
    return [(x, y_now - speed_mps * a) for a in ages]
