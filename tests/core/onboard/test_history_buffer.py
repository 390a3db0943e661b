"""Onboard history, frame by frame, equals the offline `history` sub-key row for row (to 1e-9); buffers stay
bounded; a frame out of order is refused and changes nothing."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from core.features.history import HistoryConfig, extract_history
from core.logs.contract import Obstacle, ObstacleType, PerceptionFrame
from core.logs.tracks import tracks_from_log
from core.onboard.history import BufferConfig, FrameOrderError, ObstacleBuffers
from core.sim import simulate


@pytest.fixture(scope="module")
def log():
    return simulate(31, duration_s=20.0, n_vehicles=10, n_pedestrians=4)


def test_every_frame_gives_the_offline_history_rows(log):
    offline = extract_history("rt", tracks_from_log(log), HistoryConfig())
    index = {(str(o), int(t)): i for i, (o, t) in enumerate(zip(offline.obstacle_ids, offline.timestamps_ns,
                                                                 strict=True))}
    buffers = ObstacleBuffers()
    compared = 0
    for frame in log.frames:
        buffers.add(frame)
        now = buffers.history_now("rt")
        assert sorted(now.obstacle_ids.tolist()) == sorted(o.track_id for o in frame.obstacles)
        for k, (oid, t) in enumerate(zip(now.obstacle_ids, now.timestamps_ns, strict=True)):
            i = index[(str(oid), int(t))]
            for name, col in offline.columns.items():
                a, b = now.columns[name][k], col[i]
                if np.issubdtype(b.dtype, np.floating):
                    # Times are relative to each track's first buffered sample, so interpolation can
                    # round differently in the last bits; anything beyond a nanometre is a real skew.
                    assert np.allclose(a, b, rtol=0.0, atol=1e-9), (name, oid, t, np.abs(a - b).max())
                else:
                    assert np.array_equal(a, b), (name, oid, t)
            compared += 1
    assert compared == len(offline)


def test_buffers_stay_bounded_and_forget_obstacles_that_left(log):
    cfg = BufferConfig(max_age_s=2.5, max_samples=30, forget_after_s=0.5, max_tracks=8)
    buffers = ObstacleBuffers(cfg)
    for frame in log.frames:
        buffers.add(frame)
        assert len(buffers) <= 8
        assert all(buffers.samples(o.track_id) <= 30 for o in frame.obstacles)
    last = log.frames[-1].timestamp_ns
    gone = PerceptionFrame(last + int(0.6e9), [])
    buffers.add(gone)
    assert len(buffers) == 0


def test_a_frame_out_of_order_is_refused_and_changes_nothing():
    buffers = ObstacleBuffers()
    car = Obstacle("a", ObstacleType.VEHICLE, 0.0, 0.0, 0.0, 1.0, 0.0, 4.5, 1.8)
    buffers.add(PerceptionFrame(2_000_000_000, [car]))
    with pytest.raises(FrameOrderError):
        buffers.add(PerceptionFrame(1_000_000_000, [car]))
    assert buffers.samples("a") == 1 and len(buffers.history_now()) == 1


def test_buffers_too_short_for_the_history_window_are_refused():
    with pytest.raises(Exception, match="whole history window"):
        ObstacleBuffers(BufferConfig(max_age_s=1.0))


def test_importing_the_runtime_pulls_in_no_service_dependency():
    code = ("import sys, core.onboard.history; "
            "bad = [m for m in ('torch', 'fastapi', 'celery', 'sqlalchemy') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
