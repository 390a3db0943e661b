"""Hand-built tracks on the demo map: jittering, a lane change and its finish fraction, gaps, the
empty log, and bad arguments; and the label statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.errors import ConfigError
from core.labels import Behaviour, LabelConfig, Relation, Special, annotate_labels, label_statistics
from core.labels.classes import N_SECTORS
from core.logs.contract import DriveLog, Obstacle, ObstacleType, PerceptionFrame
from core.maps.index import MapIndex
from core.sim import demo_map

T0 = 5_000_000_000
STEP_NS = 100_000_000
LANE_Y = {"X_in_0": -1.75, "X_in_1": -5.25}  # eastbound section lanes; X_in_1 is right of X_in_0


def _track_log(xy: np.ndarray, track_id: str = "7", skip: set[int] | frozenset = frozenset()) -> DriveLog:
    """One vehicle driving along `xy` (one row per 0.1 s), heading along its motion."""
    d = np.gradient(xy, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    frames = []
    for k, (x, y) in enumerate(xy.tolist()):
        obstacles = [] if k in skip else [
            Obstacle(track_id, ObstacleType.VEHICLE, x, y, float(heading[k]), d[k, 0] / 0.1, d[k, 1] / 0.1, 4.5, 1.8)
        ]
        frames.append(PerceptionFrame(T0 + k * STEP_NS, obstacles))
    return DriveLog(frames=frames)


def _east(n: int, y: np.ndarray | float, x0: float = -350.0, speed: float = 10.0) -> np.ndarray:
    x = x0 + speed * 0.1 * np.arange(n)
    return np.stack([x, np.broadcast_to(y, (n,))], axis=1).astype(float)


def test_weaving_across_a_lane_boundary_is_jittering(demo):
    graph, index = demo
    t = 0.1 * np.arange(100)
    y = -3.5 + 0.6 * np.sin(2 * math.pi * t / 1.5)  # crosses the X_in_0 / X_in_1 boundary every 0.75 s
    table = annotate_labels("jitter", _track_log(_east(100, y)), graph, index)
    label = table.columns["lane_sequence_label"]
    enough = table.columns["behaviour"] != Behaviour.UNKNOWN
    assert enough.sum() == 70
    assert np.all(label[enough] == Special.JITTERING)
    assert np.all(label[~enough] == Special.NOT_ENOUGH_FUTURE)
    stats = label_statistics([table])
    assert stats["lane_sequence"]["jittering"] == 70 and stats["samples"] == 100


def _lane_change_log() -> DriveLog:
    """Keep X_in_0 for 3 s, change right to X_in_1 over 4 s (quintic), keep it for 5 s."""
    u = np.clip((0.1 * np.arange(120) - 3.0) / 4.0, 0.0, 1.0)
    w = 10 * u**3 - 15 * u**4 + 6 * u**5
    y = LANE_Y["X_in_0"] + w * (LANE_Y["X_in_1"] - LANE_Y["X_in_0"])
    return _track_log(_east(120, y))


@pytest.mark.parametrize("fraction", [0.1, 0.25, 0.45])
def test_a_lane_change_counts_once_within_the_finish_fraction(demo, fraction):
    graph, index = demo
    table = annotate_labels("lc", _lane_change_log(), graph, index, LabelConfig(lane_change_finish_fraction=fraction))
    c = table.columns
    label = c["lane_sequence_label"]
    rows = np.flatnonzero(label >= 0)
    rel = c["lane_sequence_relation"][rows, label[rows]]
    changed = rows[rel == Relation.RIGHT]
    assert len(changed) > 0
    # The first sample labelled with the right neighbour's sequence is the first whose position at the
    # horizon is within the fraction of a lane width of X_in_1's centreline.
    y = np.array([o.y for f in _lane_change_log().frames for o in f.obstacles])
    off = np.abs(y[30:] - LANE_Y["X_in_1"]) / 3.5  # off[i]: at the horizon of sample i
    assert changed[0] == np.argmax(off <= fraction)
    # Before it the obstacle keeps its lane or is between lanes (a change in progress: AMBIGUOUS).
    before = label[: changed[0]]
    assert set(np.unique(before[before < 0])) <= {int(Special.AMBIGUOUS)}
    assert np.all(c["behaviour"][changed] == Behaviour.LANE_CHANGE_RIGHT)


def test_a_gap_in_the_track_ends_the_future_there(demo):
    graph, index = demo
    log = _track_log(_east(80, LANE_Y["X_in_0"]), skip={40, 41, 42})  # 0.4 s without the obstacle
    table = annotate_labels("gap", log, graph, index)
    unknown = table.columns["behaviour"] == Behaviour.UNKNOWN
    t = (table.timestamps_ns - T0) // STEP_NS
    # Samples whose next 3 s reach into the gap have no label; the others do.
    assert np.array_equal(unknown, ((t >= 10) & (t < 40)) | (t >= 50))


def test_an_obstacle_off_every_lane_has_no_lane_and_no_candidates(demo):
    graph, index = demo
    table = annotate_labels("off", _track_log(_east(40, -30.0)), graph, index)  # 25 m south of the road
    c = table.columns
    assert not c["lane_valid"].any() and np.all(c["lane_index"] == -1)
    assert np.all(c["lane_sequence_label"] == Special.NO_LANE) and np.all(c["lane_sequence_candidates"] == -1)
    assert np.all(c["behaviour"][:10] == Behaviour.STRAIGHT)


def test_an_empty_log_gives_an_empty_table_with_every_column(demo, scenes):
    graph, index = demo
    table = annotate_labels("empty", DriveLog(frames=[PerceptionFrame(T0, [])]), graph, index)
    full = scenes[0].annotation.labels
    assert len(table) == 0 and set(table.columns) == set(full.columns)
    for name, col in table.columns.items():
        assert col.shape[1:] == full.columns[name].shape[1:] and col.dtype == full.columns[name].dtype, name
    assert label_statistics([table])["lane_valid_share"] is None


def test_statistics_count_every_class(scenes):
    stats = label_statistics([s.annotation.labels for s in scenes])
    n = sum(len(s.annotation.labels) for s in scenes)
    assert stats["samples"] == n
    for key in ("behaviour", "exit_sector", "priority", "scenario"):
        assert sum(stats[key].values()) == n, key
    assert set(stats["exit_sector"]) >= {str(k) for k in range(N_SECTORS)}
    behaviour = np.concatenate([s.annotation.labels.columns["behaviour"] for s in scenes])
    assert stats["behaviour"]["turn_left"] == np.count_nonzero(behaviour == Behaviour.TURN_LEFT) > 0
    assert 0.99 < stats["lane_valid_share_moving_vehicles"] <= 1.0


def test_bad_configuration_and_mismatched_index_are_config_errors(demo):
    with pytest.raises(ConfigError):
        LabelConfig(horizon_s=0.0)
    with pytest.raises(ConfigError):
        LabelConfig(lane_change_finish_fraction=0.7)
    with pytest.raises(ConfigError):
        LabelConfig(max_candidates=0)
    graph, _ = demo
    with pytest.raises(ConfigError):
        annotate_labels("x", DriveLog(frames=[]), graph, MapIndex(demo_map()))
