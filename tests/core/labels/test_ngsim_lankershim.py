"""Label distributions on real NGSIM Lankershim data (../shared/data/ngsim; skipped where absent).

NGSIM has no ego and no ground truth for manoeuvres, so these are plausibility checks: lanes are found
for nearly every moving vehicle, both turns and both lane changes occur, turns happen at the junctions,
most exits are straight on, and priority falls back to normal everywhere.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from core.importers.commonroad_scenarios import import_commonroad
from core.labels import Behaviour, Priority, Scenario, annotate_labels, label_statistics
from core.logs.reader import read_log
from core.maps.index import MapIndex
from core.maps.json_format import parse_lane_graph_json

# Five scenarios that share no vehicle (see the area's overlap groups), about 25,000 obstacle samples.
NAMES = ["USA_Lanker-2_10_T-1", "USA_Lanker-2_16_T-1", "USA_Lanker-2_20_T-1", "USA_Lanker-2_25_T-1",
         "USA_Lanker-2_6_T-1"]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def tables(ngsim_dir: Path, tmp_path_factory):
    (area,) = import_commonroad([ngsim_dir / f"{n}.xml.gz" for n in NAMES], tmp_path_factory.mktemp("lanker"))
    graph = parse_lane_graph_json(area.map_path.read_bytes())
    index = MapIndex(graph)
    return [annotate_labels(p.stem, read_log(p), graph, index) for p in area.log_paths]


@pytest.fixture(scope="module")
def columns(tables):
    return {name: np.concatenate([t.columns[name] for t in tables]) for name in tables[0].columns}


def test_nearly_every_moving_vehicle_is_on_a_lane(tables):
    stats = label_statistics(tables)
    assert stats["samples"] > 20_000
    assert stats["lane_valid_share_moving_vehicles"] > 0.9


def test_turns_both_ways_mostly_at_the_junctions(tables, columns):
    b = label_statistics(tables)["behaviour"]
    assert b["turn_left"] > 50 and b["turn_right"] > 20, b
    assert b["lane_change_left"] > 10 and b["lane_change_right"] > 10, b
    assert b["stationary"] > 1000  # queues at the signals
    turning = np.isin(columns["behaviour"], [Behaviour.TURN_LEFT, Behaviour.TURN_RIGHT])
    assert np.mean(columns["scenario"][turning] == Scenario.JUNCTION) > 0.5


def test_exits_are_mostly_straight_on_with_some_to_the_right(tables):
    sectors = label_statistics(tables)["exit_sector"]
    numbered = {int(k): v for k, v in sectors.items() if k.isdigit()}
    assert max(numbered, key=numbered.get) == 0
    assert sum(numbered[k] for k in (9, 10, 11)) > 50


def test_most_decidable_lane_sequences_get_a_label(tables):
    seq = label_statistics(tables)["lane_sequence"]
    decided = seq["labelled"] + seq["jittering"] + seq["ambiguous"]
    assert seq["labelled"] / decided > 0.8, seq
    assert seq["jittering"] > 0  # real drivers do weave


def test_without_an_ego_every_obstacle_is_normal(columns):
    assert np.all(columns["priority"] == Priority.NORMAL) and not columns["priority_has_ego"].any()
