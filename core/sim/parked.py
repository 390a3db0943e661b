"""Parked (stationary) vehicles: standing on a lane outside the junction for the whole log.

They give the annotation a stationary class with known ground truth. A spot is accepted only where no
other agent's footprint ever overlaps it, so simulated traffic, which does not steer around obstacles,
never drives through a parked car.
"""

from __future__ import annotations

import numpy as np

from core.logs.contract import ObstacleType
from core.sim.agents import VehicleConfig
from core.sim.demo_map import DemoLayout
from core.sim.tracks import Track, tracks_overlap

_EDGE_CLEARANCE_M = 15.0  # not at a lane's very ends, where lanes meet the junction or the map edge


def place_parked(
    layout: DemoLayout,
    rng: np.random.Generator,
    n: int,
    n_steps: int,
    placed: list[Track],
    cfg: VehicleConfig,
    first_id: int,
    max_attempts: int = 40,
) -> list[Track]:
    """Up to `n` parked vehicles present from step 0 to `n_steps`; a spot that overlaps anyone already
    placed is redrawn, and a vehicle with no free spot in `max_attempts` draws is left out."""
    lanes = sorted(lane_id for lane_id, lane in layout.graph.lanes.items() if lane.junction_id is None)
    out: list[Track] = []
    for k in range(n):
        length = float(rng.uniform(*cfg.car_length_m))
        width = float(rng.uniform(*cfg.car_width_m))
        for _ in range(max_attempts):
            line = layout.graph.lanes[lanes[int(rng.integers(len(lanes)))]].centerline
            seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
            s_all = np.concatenate([[0.0], np.cumsum(seg)])
            if s_all[-1] < 2 * _EDGE_CLEARANCE_M:
                continue
            s = float(rng.uniform(_EDGE_CLEARANCE_M, s_all[-1] - _EDGE_CLEARANCE_M))
            i = min(int(np.searchsorted(s_all, s, side="right")) - 1, len(seg) - 1)
            d = (line[i + 1] - line[i]) / seg[i]
            xy = line[i] + (s - s_all[i]) * d
            track = Track(
                str(first_id + k),
                ObstacleType.VEHICLE,
                length,
                width,
                0,
                np.tile(xy, (n_steps, 1)),
                np.full(n_steps, float(np.arctan2(d[1], d[0]))),
                np.zeros(n_steps),
                cfg.margin_m,
            )
            if not any(tracks_overlap(track, other) for other in placed + out):
                out.append(track)
                break
    return out
