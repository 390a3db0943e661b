import dataclasses

import numpy as np
import pytest

from core.logs.contract import DriveLog, Obstacle, ObstacleType, PerceptionFrame
from core.logs.reader import read_log
from core.logs.tracks import track_types, tracks_from_log
from core.logs.writer import write_log
from tests.core.logs.samples import STEP_NS, T0_NS, sample_log


def _ob(track_id: str, x: float, obstacle_type: ObstacleType = ObstacleType.VEHICLE, length: float = 4.0):
    return Obstacle(track_id, obstacle_type, x, -x, 0.5, 1.0, 2.0, length, 2.0)


def test_tracks_are_split_by_id_and_keep_time_order():
    log = sample_log(n_frames=20)
    tracks = tracks_from_log(log)
    assert list(tracks) == ["car-1", "ped-7", "bike-3"]  # order of first appearance
    bike = tracks["bike-3"]
    assert len(bike) == 7
    np.testing.assert_array_equal(bike.timestamps_ns, T0_NS + np.arange(5, 12) * STEP_NS)
    assert bike.timestamps_ns.dtype == np.int64 and bike.x.dtype == np.float64
    expected_x = [o.x for f in log.frames for o in f.obstacles if o.track_id == "bike-3"]
    np.testing.assert_array_equal(bike.x, expected_x)
    np.testing.assert_array_equal(bike.vx, np.full(7, -4.0))
    assert bike.type is ObstacleType.BICYCLE
    car = tracks["car-1"]
    assert len(car) == 20 and np.all(np.diff(car.timestamps_ns) > 0)
    np.testing.assert_allclose(car.x, 10.0 + 5.0 * 0.1 * np.arange(20))


def test_interleaved_ids_and_columns_stay_aligned():
    frames = [
        PerceptionFrame(100, [_ob("b", 1.0), _ob("a", 2.0, length=5.0)]),
        PerceptionFrame(200, [_ob("a", 3.0, length=6.0)]),
        PerceptionFrame(300, [_ob("c", 9.0), _ob("b", 4.0), _ob("a", 5.0, length=7.0)]),
    ]
    tracks = tracks_from_log(DriveLog(frames))
    a = tracks["a"]
    np.testing.assert_array_equal(a.timestamps_ns, [100, 200, 300])
    np.testing.assert_array_equal(a.x, [2.0, 3.0, 5.0])
    np.testing.assert_array_equal(a.y, [-2.0, -3.0, -5.0])
    np.testing.assert_array_equal(a.length, [5.0, 6.0, 7.0])
    np.testing.assert_array_equal(tracks["b"].timestamps_ns, [100, 300])
    np.testing.assert_array_equal(tracks["c"].x, [9.0])


def test_a_flickering_track_gets_its_most_frequent_type():
    kinds = [ObstacleType.PEDESTRIAN, ObstacleType.BICYCLE, ObstacleType.BICYCLE, ObstacleType.UNKNOWN]
    frames = [PerceptionFrame(k + 1, [_ob("x", k, kind)]) for k, kind in enumerate(kinds)]
    log = DriveLog(frames)
    assert tracks_from_log(log)["x"].type is ObstacleType.BICYCLE
    assert track_types(log) == {"x": ObstacleType.BICYCLE}
    tie = dataclasses.replace(log, frames=frames[:2])  # one each: the earlier enum member wins
    assert tracks_from_log(tie)["x"].type is ObstacleType.PEDESTRIAN


def test_no_obstacles_means_no_tracks():
    assert tracks_from_log(DriveLog([PerceptionFrame(1, []), PerceptionFrame(2, [])])) == {}
    assert track_types(DriveLog([])) == {}


def _assert_same_tracks(got, want):
    assert list(got) == list(want)
    for track_id, track in want.items():
        other = got[track_id]
        assert (other.track_id, other.type) == (track.track_id, track.type)
        for name in ("timestamps_ns", "x", "y", "heading", "vx", "vy", "length", "width"):
            a, b = getattr(other, name), getattr(track, name)
            assert a.dtype == b.dtype and a.shape == b.shape, name
            np.testing.assert_array_equal(a, b, err_msg=name)


@pytest.mark.parametrize("encoding", ["json", "protobuf"])
def test_tracks_of_a_log_as_read_equal_those_of_the_same_log_in_memory(tmp_path, encoding):
    # read_log's frames are backed by arrays; tracks come from those arrays, and must not differ.
    path = tmp_path / "drive.mcap"
    write_log(path, sample_log(30), encoding=encoding)
    read, memory = read_log(path), sample_log(30)
    _assert_same_tracks(tracks_from_log(read), tracks_from_log(memory))
    assert track_types(read) == track_types(memory)
    # Opened and changed frames, frames dropped and reordered, frames of another log mixed in: each
    # frame is taken from wherever its current obstacles are.
    read.frames[4].obstacles.reverse()
    memory.frames[4].obstacles.reverse()
    read.frames[9].obstacles[0] = dataclasses.replace(read.frames[9].obstacles[0], x=-1.0)
    memory.frames[9].obstacles[0] = dataclasses.replace(memory.frames[9].obstacles[0], x=-1.0)
    other = read_log(path)
    picked = [0, 3, 4, 9, 12, 13, 14, 29]
    mixed = [read.frames[i] for i in picked[:4]] + other.frames[12:15] + [read.frames[29]]
    read = dataclasses.replace(read, frames=mixed)
    memory = dataclasses.replace(memory, frames=[memory.frames[i] for i in picked])
    _assert_same_tracks(tracks_from_log(read), tracks_from_log(memory))
    assert track_types(read) == track_types(memory)
