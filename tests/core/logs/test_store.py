"""Frames and plans backed by arrays behave as the plain dataclasses do, for every way a caller uses them."""

import copy
import dataclasses
import pickle

import pytest

from core.logs.columnar.store import LazyFrame, LazyPlan, unbuilt_source
from core.logs.contract import Obstacle, ObstacleType, PerceptionFrame, PlannedTrajectory
from core.logs.reader import read_log
from core.logs.writer import write_log
from tests.core.logs.samples import sample_log


@pytest.fixture(params=["json", "protobuf"])
def pair(request, tmp_path):
    """(what read_log returns, the same log made in memory)."""
    path = tmp_path / "drive.mcap"
    write_log(path, sample_log(), encoding=request.param)
    return read_log(path), sample_log()


def test_frames_are_built_on_first_access_and_then_kept(pair):
    lazy, plain = pair
    frame = lazy.frames[7]
    assert isinstance(frame, LazyFrame) and isinstance(frame, PerceptionFrame)
    assert unbuilt_source(frame) is not None
    obstacles = frame.obstacles
    assert obstacles == plain.frames[7].obstacles and type(obstacles) is list
    assert unbuilt_source(frame) is None and frame.obstacles is obstacles
    assert all(type(o) is Obstacle and type(o.type) is ObstacleType and type(o.x) is float for o in obstacles)


def test_equality_either_way_and_inequality(pair):
    lazy, plain = pair
    assert lazy == plain and plain == lazy
    assert lazy.frames[3] == plain.frames[3] and plain.frames[3] == lazy.frames[3]
    assert lazy.frames[3] != plain.frames[4] and plain.frames[4] != lazy.frames[3]
    assert lazy.plans[1] == plain.plans[1] and plain.plans[1] == lazy.plans[1]
    assert lazy.plans[1] != plain.plans[2]
    assert lazy.frames[0] != "a frame"


def test_repr_is_the_plain_dataclass_repr(pair):
    lazy, plain = pair
    assert repr(lazy) == repr(plain)
    assert repr(lazy.plans[0]).startswith("PlannedTrajectory(timestamp_ns=")


def test_pickle_and_copy_give_equal_plain_objects(pair):
    lazy, plain = pair
    back = pickle.loads(pickle.dumps(lazy))
    assert back == plain and type(back.frames[2]) is PerceptionFrame and type(back.plans[0]) is PlannedTrajectory
    assert copy.deepcopy(lazy) == plain and copy.copy(lazy.frames[5]) == plain.frames[5]
    assert dataclasses.asdict(lazy) == dataclasses.asdict(plain)


def test_changes_stick_like_on_a_plain_frame(pair):
    lazy, plain = pair
    extra = Obstacle("new", ObstacleType.UNKNOWN, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    lazy.frames[1].obstacles.append(extra)
    assert lazy.frames[1].obstacles[-1] is extra
    lazy.frames[2].obstacles = []
    lazy.frames[2].timestamp_ns += 1
    assert lazy.frames[2].obstacles == [] and lazy.frames[2].timestamp_ns == plain.frames[2].timestamp_ns + 1
    moved = dataclasses.replace(lazy.frames[3], timestamp_ns=5)
    assert moved.timestamp_ns == 5 and moved.obstacles == plain.frames[3].obstacles
    lazy.plans[0].points.pop()
    assert len(lazy.plans[0].points) == len(plain.plans[0].points) - 1


def test_unhashable_like_the_mutable_dataclasses(pair):
    lazy, _ = pair
    with pytest.raises(TypeError):
        hash(lazy.frames[0])
    with pytest.raises(TypeError):
        hash(lazy.plans[0])
    with pytest.raises(AttributeError):
        lazy.frames[0].no_such_field  # noqa: B018 - the access is the test


def test_lazy_plan_type(pair):
    lazy, _ = pair
    assert isinstance(lazy.plans[0], LazyPlan) and isinstance(lazy.plans[0], PlannedTrajectory)
