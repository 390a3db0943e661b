
import numpy as np

from core.features.annotate import AnnotateConfig, annotate_tracks
from core.features.history import HistoryConfig, extract_history
from core.features.sampling import sample_track
from core.features.table import FeatureTable
from tests.support import ArrayTrack


def _line_track(n: int, vx: float = 2.0, dt_s: float = 0.1, t0_ns: int = 10**9) -> ArrayTrack:
    t = t0_ns + (np.arange(n) * dt_s * 1e9).astype(np.int64)
    x = np.arange(n) * dt_s * vx
    return ArrayTrack(t, x, np.zeros(n), np.zeros(n), np.full(n, vx), np.zeros(n), "vehicle", 4.5, 1.8)


def test_sample_track_interpolates_and_refuses_to_bridge_gaps():
    times = np.array([0.0, 0.1, 0.2, 1.2, 1.3])
    xy = np.stack([times * 10, np.zeros(5)], axis=1)
    pos, ok = sample_track(times, xy, np.array([0.05, 0.2, 0.7, 1.25, 1.4, -0.1]), max_gap_s=0.25)
    assert ok.tolist() == [True, True, False, True, False, False]
    np.testing.assert_allclose(pos[[0, 1, 3], 0], [0.5, 2.0, 12.5])


def test_annotation_future_is_the_logged_future():
    tr = _line_track(50)
    table = annotate_tracks("rt-1", {"a": tr}, AnnotateConfig(horizon_s=3.0))
    assert len(table) == 50
    fut, ok = table.columns["future_xy"], table.columns["future_valid"]
    assert fut.shape == (50, 30, 2)
    # At sample 0 the whole 3 s future exists; at sample 40 only 9 steps remain in the log.
    assert ok[0].all() and ok[40, :9].all() and not ok[40, 9:].any()
    np.testing.assert_allclose(fut[0, :, 0], tr.x[1:31], atol=1e-5)


def test_history_is_oldest_first_with_current_last_and_masked_before_track_start():
    tr = _line_track(30)
    table = extract_history("rt-1", {"a": tr}, HistoryConfig(history_steps=20))
    h, ok = table.columns["history_xy"], table.columns["history_valid"]
    np.testing.assert_allclose(h[25, -1], [tr.x[25], 0.0])
    np.testing.assert_allclose(h[25, 0], [tr.x[6], 0.0])
    assert ok[5].sum() == 6 and ok[5, -6:].all()


def test_feature_table_round_trip_and_alignment():
    tr = _line_track(12)
    table = extract_history("rt-9", {"b": tr, "a": tr})
    back = FeatureTable.from_bytes(table.to_bytes())
    assert back.road_test_id == "rt-9" and back.keys() == table.keys()
    for name in table.columns:
        np.testing.assert_array_equal(back.columns[name], table.columns[name])
    subset = table.take(np.array([20, 3]))
    np.testing.assert_array_equal(table.align_to(subset), [20, 3])


def test_relative_history_is_in_the_obstacle_frame():
    # Driving north (heading +90°) at 2 m/s: the past lies straight behind, i.e. at negative x.
    n = 30
    t = 10**9 + (np.arange(n) * 1e8).astype(np.int64)
    y = np.arange(n) * 0.2
    tr = ArrayTrack(t, np.full(n, 5.0), y, np.full(n, np.pi / 2), np.zeros(n), np.full(n, 2.0), "vehicle", 4.5, 1.8)
    table = extract_history("rt", {"a": tr}, HistoryConfig(history_steps=20))
    rel, ok = table.columns["history_rel_xy"][25], table.columns["history_valid"][25]
    np.testing.assert_allclose(rel[-1], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rel[0], [-19 * 0.2, 0.0], atol=1e-9)
    assert ok.all()
    np.testing.assert_allclose(table.columns["history_rel_heading"][25], 0.0, atol=1e-12)
    np.testing.assert_allclose(table.columns["history_speed"][25], 2.0)


def test_heading_history_does_not_jump_at_the_seam():
    n = 25
    t = 10**9 + (np.arange(n) * 1e8).astype(np.int64)
    heading = np.pi - 0.01 + np.arange(n) * 0.002  # crosses +π, stored wrapped to -π
    wrapped = np.angle(np.exp(1j * heading))
    tr = ArrayTrack(t, np.zeros(n), np.zeros(n), wrapped, np.zeros(n), np.zeros(n), "vehicle", 4.5, 1.8)
    rel = extract_history("rt", {"a": tr}).columns["history_rel_heading"][24]
    np.testing.assert_allclose(rel[-5:], [-0.008, -0.006, -0.004, -0.002, 0.0], atol=1e-9)
