"""Batched map matching (core.labels.lane_geometry) agrees with MapIndex.nearest_lanes point by point."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.labels.lane_geometry import lane_geometry, wrap
from core.maps.commonroad import parse_commonroad_map
from core.maps.index import MapIndex
from core.sim import demo_map
from tests.core.maps.helpers import ngsim_file


def _random_poses(graph, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points scattered around lane centrelines (up to 4 m off), headings near the lane's or random."""
    lanes = sorted(graph.lanes)
    xs, ys, hs = [], [], []
    for _ in range(n):
        line = graph.lanes[lanes[rng.integers(len(lanes))]].centerline
        i = int(rng.integers(len(line) - 1))
        t = rng.random()
        p = line[i] + t * (line[i + 1] - line[i])
        d = line[i + 1] - line[i]
        h = math.atan2(d[1], d[0])
        off = rng.normal(0.0, 1.5, 2)
        xs.append(p[0] + off[0])
        ys.append(p[1] + off[1])
        hs.append(h + rng.normal(0.0, 0.3) if rng.random() < 0.8 else rng.uniform(-math.pi, math.pi))
    return np.array(xs), np.array(ys), np.array(hs)


def _assert_parity(graph, n: int, seed: int) -> None:
    index = MapIndex(graph)
    geom = lane_geometry(index)
    x, y, h = _random_poses(graph, np.random.default_rng(seed), n)
    m = geom.match(x, y, h, radius_m=5.0, max_heading_diff_rad=math.pi / 4, k=3, valid_margin_m=0.5)
    mismatches = 0
    for i in range(n):
        expected = index.nearest_lanes(float(x[i]), float(y[i]), float(h[i]), max_distance_m=5.0, k=3)
        got = [geom.lane_ids[c] for c in m.lane[i] if c >= 0]
        if got != [e.lane_id for e in expected]:
            # Only a tie in distance may order two lanes differently (both ways are nearest).
            d = [e.distance_m for e in expected]
            assert len(got) == len(expected) and np.allclose(sorted(d), sorted(m.distance_m[i, : len(d)])), i
            mismatches += 1
            continue
        for j, e in enumerate(expected):
            assert m.distance_m[i, j] == pytest.approx(e.distance_m, abs=1e-7)
            assert m.s_m[i, j] == pytest.approx(e.s_m, abs=1e-6)
            assert m.lateral_m[i, j] == pytest.approx(e.lateral_m, abs=1e-6)
            assert abs(wrap(m.heading_diff_rad[i, j] - e.heading_diff_rad)) < 1e-6
    assert mismatches <= n // 100
    assert (m.lane >= 0).sum() > n  # the points do match lanes, several per point on average


def test_batched_matching_equals_map_index_on_the_demo_map():
    _assert_parity(demo_map(), 600, seed=1)


def test_batched_matching_equals_map_index_on_ngsim_lankershim():
    graph = parse_commonroad_map(ngsim_file("USA_Lanker-2_10_T-1.xml.gz"))
    _assert_parity(graph, 600, seed=2)


def test_validity_uses_distance_so_points_past_a_lane_end_are_off_it():
    graph = demo_map()
    geom = lane_geometry(MapIndex(graph))
    line = graph.lanes["X_in_2"].centerline  # the lane drop: nothing continues it
    start, d = line[0], (line[1] - line[0]) / np.linalg.norm(line[1] - line[0])
    before = start - 3.0 * d  # on the lane's axis but 3 m before it begins
    on = start + 3.0 * d
    pts = np.array([before, on])
    h = np.full(2, math.atan2(d[1], d[0]))
    m = geom.match(pts[:, 0], pts[:, 1], h, 5.0, math.pi / 4, 3, 0.5)
    code = geom.code["X_in_2"]
    j_before = list(m.lane[0]).index(code)
    assert abs(m.lateral_m[0, j_before]) < 1e-9 and not m.valid[0, j_before]
    assert m.valid[1, list(m.lane[1]).index(code)]


def test_direct_projection_matches_the_map_index_projection():
    graph = demo_map()
    index = MapIndex(graph)
    geom = lane_geometry(index)
    x, y, _ = _random_poses(graph, np.random.default_rng(3), 50)
    lanes = np.array([geom.code[sorted(graph.lanes)[i % len(graph.lanes)]] for i in range(50)])
    s, lateral, heading = geom.project(x, y, lanes)
    for i in range(50):
        lane_id = geom.lane_ids[lanes[i]]
        (e,) = [m for m in index.nearest_lanes(x[i], y[i], None, max_distance_m=1e6, k=10_000) if m.lane_id == lane_id]
        assert s[i] == pytest.approx(e.s_m, abs=1e-6) and lateral[i] == pytest.approx(e.lateral_m, abs=1e-6)
        assert heading[i] == pytest.approx(index.lane_heading_at(lane_id, e.s_m), abs=1e-9)
