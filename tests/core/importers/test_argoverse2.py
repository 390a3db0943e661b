"""The Argoverse 2 importer on files written in the published format (argoverse2_fixture.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from core.errors import ImportDataError
from core.importers.argoverse2 import import_argoverse2
from core.logs.reader import read_log
from core.maps.io import load_map
from tests.core.importers.argoverse2_fixture import CITY, CITY_OFFSET, write_scenario


def test_scenarios_become_logs_and_their_city_one_merged_map(tmp_path):
    dirs = [write_scenario(tmp_path / "src", seed) for seed in range(2)]
    (city,) = import_argoverse2(dirs, tmp_path / "out")
    assert city.city == CITY and [p.name for p in city.logs] == [f"{d.name}.mcap" for d in dirs]
    graph = load_map(city.map_path.read_bytes())
    assert len(graph.lanes) == 20 and len(graph.crosswalks) == 1
    # is_intersection lanes make the junction; the successor past the local map's edge is dropped.
    assert len(graph.junctions) == 1
    assert sum(lane.junction_id is not None for lane in graph.lanes.values()) == 12
    assert all("999999" not in lane.successors for lane in graph.lanes.values())
    entry = graph.lanes["100000"]  # e-in, in the city frame
    np.testing.assert_allclose(entry.centerline[0], [-70 + CITY_OFFSET[0], -1.75 + CITY_OFFSET[1]])
    assert len(entry.successors) == 3 and all(graph.lanes[s].junction_id for s in entry.successors)
    log = read_log(city.logs[0])
    assert len(log.frames) == 110 and log.metadata.road_test_id == dirs[0].name and log.metadata.area == CITY
    assert log.frames[1].timestamp_ns - log.frames[0].timestamp_ns == 100_000_000
    first = log.frames[0].obstacles[0]
    assert first.type == "vehicle" and first.x > CITY_OFFSET[0] - 71 and (first.length, first.width) == (4.5, 1.9)


def test_a_bad_scenario_names_itself_and_writes_nothing(tmp_path):
    d = write_scenario(tmp_path / "src", 0)
    (d / next(p.name for p in d.glob("log_map_archive_*.json"))).write_text(json.dumps({"nothing": 1}))
    with pytest.raises(ImportDataError, match="not an Argoverse 2 log map"):
        import_argoverse2([d], tmp_path / "out")
    assert not (tmp_path / "out").exists()
    (d / "scenario_extra.parquet").write_bytes(b"")
    with pytest.raises(ImportDataError, match="exactly one scenario_"):
        import_argoverse2([d], tmp_path / "out")
