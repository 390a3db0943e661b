"""A simulated log, read back from disk: manoeuvres, pedestrians, ego, noise, spacing, determinism."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon

from core.errors import ConfigError
from core.logs.contract import ObstacleType
from core.logs.reader import read_log
from core.logs.writer import write_log
from core.sim import demo_map, generate_demo_area, simulate
from core.sim.scenario import ScenarioConfig

SEED = 0


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    path = tmp_path_factory.mktemp("sim") / "demo.mcap"
    write_log(path, simulate(SEED), encoding="protobuf")
    return read_log(path)


@pytest.fixture(scope="module")
def tracks(log):
    """track id -> dict of per-frame arrays (frame index, x, y, heading, vx, vy) plus type and size."""
    rows: dict[str, list] = defaultdict(list)
    meta = {}
    for k, frame in enumerate(log.frames):
        for o in frame.obstacles:
            rows[o.track_id].append((k, o.x, o.y, o.heading, o.vx, o.vy))
            meta.setdefault(o.track_id, set()).add((o.type, o.length, o.width))
    out = {}
    for tid, r in rows.items():
        a = np.array(r)
        (kind, length, width), *rest = meta[tid]
        assert not rest, f"type or size of track {tid} changes"
        out[tid] = {
            "k": a[:, 0].astype(int),
            "xy": a[:, 1:3],
            "h": a[:, 3],
            "v": a[:, 4:6],
            "type": kind,
            "length": length,
            "width": width,
        }
    return out


def _vehicles(tracks):
    return {t: d for t, d in tracks.items() if d["type"] == ObstacleType.VEHICLE}


def _net_heading_change(d) -> float:
    h = np.unwrap(d["h"])
    return float(np.median(h[-5:]) - np.median(h[:5]))


def _straight_runs(d, min_steps: int = 30):
    """Lateral coordinates of stretches driven along a map axis, lane changes included
    (their heading stays within ~8 degrees of the lane; every lane outside
    the junction is axis-aligned, so the lateral coordinate is x or y)."""
    h = d["h"]
    along_x = np.abs(np.sin(h)) < np.sin(np.radians(15))
    along_y = np.abs(np.cos(h)) < np.sin(np.radians(15))
    axis = np.where(along_x, 0, np.where(along_y, 1, -1))
    # Runs of constant axis and driving direction.
    key = axis * 4 + np.sign(np.round(np.cos(h) + np.sin(h), 3)).astype(int)
    bounds = np.flatnonzero(np.diff(key)) + 1
    for run in np.split(np.arange(len(h)), bounds):
        if len(run) >= min_steps and axis[run[0]] >= 0:
            yield d["xy"][run, 1 - axis[run[0]]]


def _lane_changes(d):
    """Lateral coordinate series of straight stretches whose lateral position shifts by ~a lane."""
    out = []
    for lat in _straight_runs(d):
        shift = float(np.median(lat[-10:]) - np.median(lat[:10]))
        if abs(abs(shift) - 3.5) < 0.4:
            out.append(lat - np.median(lat[:10]))
    return out


def test_log_has_frames_at_10_hz_with_metadata(log):
    assert len(log.frames) == 600
    steps = np.diff([f.timestamp_ns for f in log.frames])
    assert set(steps.tolist()) == {100_000_000}
    assert log.metadata.area == "demo"
    assert log.metadata.road_test_id == f"sim-demo-{SEED}"


def test_vehicles_turn_left_turn_right_and_change_lanes(tracks):
    vehicles = _vehicles(tracks)
    changes = {t: _net_heading_change(d) for t, d in vehicles.items()}
    lefts = [t for t, c in changes.items() if abs(c - np.pi / 2) < np.radians(10)]
    rights = [t for t, c in changes.items() if abs(c + np.pi / 2) < np.radians(10)]
    straight = [t for t, c in changes.items() if abs(c) < np.radians(3)]
    lane_changers = [t for t, d in vehicles.items() if _lane_changes(d)]
    keeping_lane = [t for t in straight if t not in lane_changers]
    assert lefts and rights and lane_changers and keeping_lane, (lefts, rights, lane_changers, keeping_lane)
    # Nobody drifts: outside lane changes a straight stretch stays within a few cm of its lane.
    for t in keeping_lane:
        for lat in _straight_runs(vehicles[t]):
            assert np.ptp(lat) < 0.3, t


def test_lane_changes_take_three_to_five_seconds(tracks):
    durations = []
    for d in _vehicles(tracks).values():
        for lat in _lane_changes(d):
            lat = lat * np.sign(np.median(lat[-10:]))
            shift = np.median(lat[-10:])
            # First crossings of 10% and 90% of the shift; a quintic takes 50.7% of its time between them.
            i10 = np.argmax(lat > 0.1 * shift)
            i90 = np.argmax(lat > 0.9 * shift)
            durations.append((i90 - i10) * 0.1 / 0.507)
    assert durations and all(2.6 < t < 5.4 for t in durations), durations


def test_pedestrians_cross_a_crosswalk_at_walking_speed(tracks):
    crosswalks = [Polygon(c.polygon) for c in demo_map().crosswalks.values()]
    peds = {t: d for t, d in tracks.items() if d["type"] == ObstacleType.PEDESTRIAN}
    assert len(peds) >= 5
    for d in peds.values():
        assert d["length"] < 0.8 and d["width"] < 0.8
        path = LineString(d["xy"])
        assert any(path.intersection(c).length > 10.0 for c in crosswalks)
        speed = np.linalg.norm(d["v"], axis=1)
        walking = speed[speed > 0.5]
        assert 1.0 < np.median(walking) < 1.7


def test_ego_publishes_poses_and_8s_plans_it_then_follows(log):
    assert len(log.ego_poses) == len(log.plans) == len(log.frames)
    poses = np.array([(p.x, p.y) for p in log.ego_poses])
    assert np.linalg.norm(poses[-1] - poses[0]) > 100.0  # it drives
    for k in (0, 200, 450):
        plan = log.plans[k]
        assert plan.timestamp_ns == log.frames[k].timestamp_ns
        rel = [p.relative_time_s for p in plan.points]
        assert rel[0] == 0.0 and rel[-1] == pytest.approx(8.0) and len(rel) == 81
        # Point i of the plan is where the localization puts the ego i steps later (noise ~1 cm).
        for i in (0, 30, 80):
            if k + i < len(poses):
                np.testing.assert_allclose([plan.points[i].x, plan.points[i].y], poses[k + i], atol=0.06)


def test_perception_noise_is_a_few_centimetres(tracks):
    sigmas = []
    for d in _vehicles(tracks).values():
        if len(d["k"]) < 50:
            continue
        # Second differences cancel smooth motion; white noise of std s gives std sqrt(6) s.
        dd = d["xy"][2:] - 2 * d["xy"][1:-1] + d["xy"][:-2]
        sigmas.append(np.median(np.abs(dd)) / 0.6745 / np.sqrt(6))
    assert 0.015 < np.median(sigmas) < 0.06


def test_velocity_and_heading_agree_with_the_motion(tracks):
    for tid, d in _vehicles(tracks).items():
        fd = (d["xy"][2:] - d["xy"][:-2]) / 0.2
        v = d["v"][1:-1]
        assert np.median(np.linalg.norm(fd - v, axis=1)) < 0.4, tid
        moving = np.linalg.norm(v, axis=1) > 3.0
        dh = np.angle(np.exp(1j * (d["h"][1:-1][moving] - np.arctan2(v[moving, 1], v[moving, 0]))))
        assert np.all(np.abs(dh) < 0.1), tid


def test_tracks_appear_and_disappear_without_gaps(log, tracks):
    first = {o.track_id for o in log.frames[0].obstacles}
    last = {o.track_id for o in log.frames[-1].obstacles}
    assert first and last and first != last
    for tid, d in tracks.items():
        assert np.all(np.diff(d["k"]) == 1), f"track {tid} has a gap"
    assert any(d["k"][0] > 0 for d in tracks.values())
    assert any(d["k"][-1] < len(log.frames) - 1 for d in tracks.values())


def test_perception_range_limits_what_is_seen():
    ranged = simulate(SEED, duration_s=30.0, config=ScenarioConfig(perception_range_m=50.0))
    full = simulate(SEED, duration_s=30.0)
    assert any(f.obstacles for f in ranged.frames)
    for near, every, pose in zip(ranged.frames, full.frames, full.ego_poses, strict=True):
        # The same world, only filtered: what is seen is what the unlimited log has within the range.
        assert all(o in every.obstacles for o in near.obstacles)
        dist = {o.track_id: np.hypot(o.x - pose.x, o.y - pose.y) for o in every.obstacles}
        seen = {o.track_id for o in near.obstacles}
        assert all(dist[t] < 50.2 for t in seen)
        assert {t for t, d in dist.items() if d < 49.8} <= seen
    assert sum(map(len, (f.obstacles for f in full.frames))) > 2 * sum(map(len, (f.obstacles for f in ranged.frames)))


def test_sizes_by_type(tracks):
    for d in _vehicles(tracks).values():
        assert 4.0 <= d["length"] <= 9.5 and 1.7 <= d["width"] <= 2.6


def test_agents_never_overlap(log):
    ego = {p.timestamp_ns: np.array([p.x, p.y]) for p in log.ego_poses}
    closest_vv, closest_pv = np.inf, np.inf
    for frame in log.frames:
        veh = [np.array([o.x, o.y]) for o in frame.obstacles if o.type == ObstacleType.VEHICLE]
        veh.append(ego[frame.timestamp_ns])
        ped = [np.array([o.x, o.y]) for o in frame.obstacles if o.type == ObstacleType.PEDESTRIAN]
        v = np.array(veh)
        dv = np.linalg.norm(v[:, None] - v[None], axis=2) + np.eye(len(v)) * 1e9
        closest_vv = min(closest_vv, dv.min())
        if ped:
            closest_pv = min(closest_pv, np.linalg.norm(np.array(ped)[:, None] - v[None], axis=2).min())
    # Side by side in adjacent lanes is 3.5 m; footprints with margins keep centres further apart.
    assert closest_vv > 2.8
    assert closest_pv > 1.4


def test_same_seed_same_bytes_and_different_seeds_differ(tmp_path: Path):
    a = generate_demo_area(tmp_path / "a", n_logs=2, seed=5, duration_s=15.0, encoding="mixed")
    b = generate_demo_area(tmp_path / "b", n_logs=2, seed=5, duration_s=15.0, encoding="mixed")
    assert a["encodings"] == ["json", "protobuf"]
    assert a["map"].read_bytes() == b["map"].read_bytes()
    for pa, pb in zip(a["logs"], b["logs"], strict=True):
        assert pa.read_bytes() == pb.read_bytes()
    assert a["seeds"][0] != a["seeds"][1]
    la, lb = (read_log(p) for p in a["logs"])
    assert la.metadata.road_test_id != lb.metadata.road_test_id
    pos_a = [(o.x, o.y) for o in la.frames[50].obstacles]
    pos_b = [(o.x, o.y) for o in lb.frames[50].obstacles]
    assert pos_a != pos_b
    c = generate_demo_area(tmp_path / "c", n_logs=1, seed=6, duration_s=15.0)
    assert c["logs"][0].read_bytes() != a["logs"][0].read_bytes()
    assert sorted(p.name for p in (tmp_path / "a" / "logs").iterdir()) == ["demo_0.mcap", "demo_1.mcap"]


def test_same_seed_same_bytes_in_another_process(tmp_path: Path):
    """Nothing may depend on per-process state such as str hashing (set order)."""
    here = generate_demo_area(tmp_path / "here", n_logs=1, seed=9, duration_s=10.0)
    code = (
        "import sys; from core.sim import generate_demo_area; "
        "generate_demo_area(sys.argv[1], n_logs=1, seed=9, duration_s=10.0)"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "there")],
        check=True,
        env=env,
        cwd=Path(__file__).resolve().parents[3],
    )
    assert (tmp_path / "there" / "logs" / "demo_0.mcap").read_bytes() == here["logs"][0].read_bytes()


def test_bad_arguments_are_config_errors(tmp_path: Path):
    with pytest.raises(ConfigError):
        simulate(1, area="elsewhere")
    with pytest.raises(ConfigError):
        simulate(1, duration_s=0.0)
    with pytest.raises(ConfigError):
        generate_demo_area(tmp_path, encoding="xml")
    assert not (tmp_path / "map.json").exists()
