"""Intentions of an obstacle and the reference path of each: its candidate lane sequences on a regular
road, the exits of the junction it is in or approaching, or, without a lane, straight ahead.

The candidates are the annotation's own (core.labels.candidates, core.labels.junction_exit), so the
intention models' classes and the generator's paths are the same objects: offboard they come from the
label table's columns, onboard `search_lane_sequences` finds them for a frame's obstacles with the same
functions.
"""

from __future__ import annotations

import numpy as np

from core.labels.candidates import build_candidates
from core.labels.classes import Scenario
from core.labels.config import LabelConfig
from core.labels.lane_assignment import assign_points
from core.labels.lane_geometry import LaneGeometry
from core.trajectory.config import GenerationConfig
from core.trajectory.generate import Intention, ObstacleState
from core.trajectory.reference import route_reference, route_to_exit, straight_reference


def reach_m(speed_mps: float, cfg: GenerationConfig) -> float:
    """Road needed ahead: the fastest profile of the grid over the horizon, plus a margin."""
    t = cfg.horizon_s
    return speed_mps * t + 0.5 * max(max(cfg.mean_accels_mps2), 0.0) * t * t + 20.0


def _normalised(prior: np.ndarray) -> np.ndarray:
    prior = np.clip(np.asarray(prior, dtype=np.float64), 0.0, None)
    total = prior.sum()
    return prior / total if total > 0 else np.full(len(prior), 1.0 / max(len(prior), 1))


def lane_sequence_intentions(geom: LaneGeometry, state: ObstacleState, routes: list[tuple[int, ...]],
                             prior: np.ndarray | None, cfg: GenerationConfig) -> list[Intention]:
    prior = _normalised(np.ones(len(routes)) if prior is None else prior)
    need = reach_m(state.speed_mps, cfg)
    # Routes start at the beginning of the obstacle's lane: the whole first lane may lie behind it.
    return [Intention(route_reference(geom, r, need + float(geom.length_m[r[0]]), cfg.path_extension_m), float(p),
                      f"lane_sequence {i}")
            for i, (r, p) in enumerate(zip(routes, prior, strict=True))]


def exit_intentions(geom: LaneGeometry, state: ObstacleState, lane: int, slot_lanes: np.ndarray,
                    prior: np.ndarray | None, cfg: GenerationConfig) -> list[Intention]:
    """One intention per available exit sector (slot_lanes (12,) lane codes, -1 empty) that the lane
    graph connects to `lane`; the prior is renormalised over those."""
    need = reach_m(state.speed_mps, cfg)
    sectors, routes = [], []
    for sector, exit_lane in enumerate(np.asarray(slot_lanes).tolist()):
        if exit_lane < 0:
            continue
        route = route_to_exit(geom, lane, exit_lane)
        if route is not None:
            sectors.append(sector)
            routes.append(route)
    p = _normalised(np.ones(len(sectors)) if prior is None else np.asarray(prior)[sectors])
    return [Intention(route_reference(geom, r, need + float(geom.length_m[lane]), cfg.path_extension_m), float(q),
                      f"exit sector {s}")
            for s, r, q in zip(sectors, routes, p, strict=True)]


def straight_intention(state: ObstacleState, cfg: GenerationConfig) -> list[Intention]:
    path = straight_reference(state.x, state.y, state.heading, reach_m(state.speed_mps, cfg) + cfg.path_extension_m)
    return [Intention(path, 1.0, "straight")]


def row_intentions(geom: LaneGeometry, state: ObstacleState, scene: dict[str, np.ndarray],
                   sequences: list[list[int]], cfg: GenerationConfig,
                   exit_prior: np.ndarray | None = None, sequence_prior: np.ndarray | None = None) -> list[Intention]:
    """The intentions of one label-table row (`scene` holds its columns): exits in the junction
    scenario, else its lane-sequence candidates, else straight. Priors are the intention models'
    probabilities for the row (None: uniform)."""
    lane = int(scene["lane_index"])
    if int(scene["scenario"]) == int(Scenario.JUNCTION) and lane >= 0:
        found = exit_intentions(geom, state, lane, scene["exit_slot_lanes"], exit_prior, cfg)
        if found:
            return found
    ids = np.asarray(scene["lane_sequence_candidates"])
    slots = np.flatnonzero(ids >= 0)
    if len(slots):
        routes = [tuple(sequences[int(ids[k])]) for k in slots]
        prior = None if sequence_prior is None else np.asarray(sequence_prior)[slots]
        return lane_sequence_intentions(geom, state, routes, prior, cfg)
    return straight_intention(state, cfg)


def search_lane_sequences(geom: LaneGeometry, states: list[ObstacleState],
                          label_cfg: LabelConfig) -> list[list[tuple[int, ...]]]:
    """Onboard path search for a frame: map-match every obstacle at once, then the candidate lane
    sequences of each (memoised per lane and arclength bucket on the map's geometry)."""
    if not states:
        return []
    x = np.array([s.x for s in states])
    y = np.array([s.y for s in states])
    h = np.array([s.heading for s in states])
    v = np.array([s.speed_mps for s in states])
    a = assign_points(geom, x, y, h, np.zeros(len(states), bool), label_cfg)
    cands = build_candidates(geom, a, v, label_cfg)
    return [[cands.sequences[i] for i in row[row >= 0].tolist()] for row in cands.ids]
