import math

import numpy as np
import pytest

from core.logs.contract import DriveLog, ObstacleType
from core.logs.tracks import Track, tracks_from_log
from core.raster import RasterConfig, StaticLayer, agents_from_tracks, render_raster, render_static_layer
from core.sim import demo_map, simulate

T0 = 5 * 10**9
STEP_NS = 10**8


def _track(track_id: str, n: int, heading=None, t0_ns: int = T0, vx: float = 10.0, drop=()) -> Track:
    keep = np.setdiff1d(np.arange(n), np.asarray(drop, dtype=int))
    ts = t0_ns + keep.astype(np.int64) * STEP_NS
    x = keep * 0.1 * vx
    h = np.zeros(len(keep)) if heading is None else np.asarray(heading, dtype=float)[keep]
    z = np.zeros(len(keep))
    return Track(track_id, ObstacleType.VEHICLE, ts, x.astype(float), z, h, np.full(len(keep), vx), z,
                 np.linspace(4.0, 4.6, len(keep)), np.full(len(keep), 1.8))


def test_history_samples_oldest_first_up_to_the_frame():
    tracks = {"b": _track("b", 30), "a": _track("a", 30, t0_ns=T0 + 5 * STEP_NS)}
    now = T0 + 20 * STEP_NS
    agents = agents_from_tracks(tracks, now, history_s=1.0, step_s=0.1)
    assert agents.track_ids == ("a", "b")  # by id, not by log order
    b = agents.index("b")
    np.testing.assert_allclose(agents.xy[b, :, 0], np.arange(10, 21) * 1.0, atol=1e-9)
    assert agents.valid[b].all()
    # "a" started 1.5 s before now, so its whole second of history is there; 0.5 s after its start
    # only the last half is.
    assert agents.valid[agents.index("a")].all()
    agents = agents_from_tracks(tracks, T0 + 10 * STEP_NS, history_s=1.0, step_s=0.1)
    a = agents.index("a")
    assert agents.valid[a].tolist() == [False] * 5 + [True] * 6
    assert np.all(agents.xy[a, :5] == 0.0) and np.all(agents.heading[a, :5] == 0.0)
    # The extent is the one at the frame, not an average.
    assert agents.length[agents.index("b")] == pytest.approx(4.0 + 0.6 * 10 / 29)


def test_only_tracks_in_the_frame_and_gaps_are_not_bridged():
    tracks = {"gone": _track("gone", 10), "gap": _track("gap", 30, drop=range(12, 17))}
    agents = agents_from_tracks(tracks, T0 + 20 * STEP_NS, history_s=1.0, step_s=0.1)
    assert agents.track_ids == ("gap",)
    # Samples 12..16 are missing: 0.6 s without a position is longer than max_gap_s.
    assert agents.valid[0].tolist() == [True, True, False, False, False, False, False, True, True, True, True]
    # Between frames there is no frame: an agent appears only at its own timestamps.
    assert agents_from_tracks(tracks, T0 + 20 * STEP_NS + STEP_NS // 2, 1.0, 0.1).track_ids == ()


def test_heading_is_interpolated_across_the_wrap():
    heading = np.where(np.arange(30) % 2 == 0, math.radians(179), math.radians(-179))
    # Query half-way between samples (the log is at 0.1 s, the raster history at 0.05 s offsets).
    tracks = {"w": _track("w", 30, heading=heading)}
    agents = agents_from_tracks(tracks, T0 + 20 * STEP_NS, history_s=1.0, step_s=0.05)
    odd = agents.heading[0, 1::2]  # between a +179 and a -179 sample
    assert np.all(np.abs(np.abs(odd) - math.pi) < 1e-6)


def test_training_and_onboard_paths_give_byte_identical_rasters():
    """Training: the whole log's tracks and a freshly drawn layer. Onboard: only the frames a runtime
    buffers (the last history_s + max_gap_s) and the layer loaded from its cached bytes."""
    config = RasterConfig()
    log = simulate(7, duration_s=12.0)
    layer = render_static_layer(demo_map(), config, bounds_m=(-200.0, -200.0, 200.0, 200.0))
    cached = StaticLayer.from_bytes(layer.to_bytes())
    training_tracks = tracks_from_log(log)
    checked = 0
    for frame_index in (15, 60, 110):
        now = log.frames[frame_index].timestamp_ns
        window_ns = round((config.history_s + config.max_gap_s) * 1e9)
        buffered = [f for f in log.frames if now - window_ns <= f.timestamp_ns <= now]
        onboard_tracks = tracks_from_log(DriveLog(frames=buffered, metadata=log.metadata))
        train = agents_from_tracks(training_tracks, now, config.history_s, config.step_s, config.max_gap_s)
        board = agents_from_tracks(onboard_tracks, now, config.history_s, config.step_s, config.max_gap_s)
        assert train.track_ids == board.track_ids
        for name in ("xy", "heading", "valid", "length", "width"):
            assert np.array_equal(getattr(train, name), getattr(board, name)), name
        for i, track_id in enumerate(train.track_ids):
            if not -190 < train.xy[i, -1, 0] < 190 or not -190 < train.xy[i, -1, 1] < 190:
                continue
            a = render_raster(layer, train, i, config)
            b = render_raster(cached, board, board.index(track_id), config)
            assert a.image.tobytes() == b.image.tobytes(), track_id
            assert np.array_equal(a.world_to_raster, b.world_to_raster)
            checked += 1
    assert checked >= 20
