"""The INTERACTION importer on files written in the dataset's published format (interaction_fixture.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from api.cli.main import app
from core.errors import ImportDataError
from core.importers.interaction import import_interaction
from core.logs.reader import read_log
from core.maps.io import load_map
from tests.core.importers.interaction_fixture import location_osm, write_recording


@pytest.fixture
def dataset(tmp_path):
    (tmp_path / "DR_TEST_Crossing.osm").write_bytes(location_osm())
    tracks = [write_recording(tmp_path, n, seed=n, seconds=12.0) for n in range(2)]
    return tmp_path, tracks


def test_recordings_become_logs_and_the_location_a_map_in_the_tracks_frame(dataset):
    src, tracks = dataset
    done = import_interaction(tracks, src / "DR_TEST_Crossing.osm", src / "out")
    assert done.location == "DR_TEST_Crossing" and [p.name for p in done.logs] == [
        "DR_TEST_Crossing_000.mcap", "DR_TEST_Crossing_001.mcap"]
    graph = load_map(done.map_path.read_bytes())
    # Lat/lon projected as the dataset's own tools do: the map lands where its tracks are made.
    np.testing.assert_allclose(graph.lanes["e-in"].centerline, [[-70, -1.75], [-10, -1.75]], atol=1e-6)
    assert len(graph.lanes) == 20 and len(graph.junctions) == 1 and not done.map_report.skipped
    log = read_log(done.logs[0])
    assert log.metadata.road_test_id == "DR_TEST_Crossing_000"
    assert [f.timestamp_ns for f in log.frames[:2]] == [100_000_000, 200_000_000]
    first = {o.track_id: o for o in log.frames[0].obstacles}
    assert {"V0", "P1", "P2"} <= set(first)
    assert first["P2"].type == "pedestrian" and math.isclose(first["P2"].heading, math.pi)
    assert (first["P1"].x, first["P1"].length) == (-12.0, 0.5)
    assert first["V0"].type == "vehicle" and first["V0"].length == 4.5
    assert done.obstacles["DR_TEST_Crossing_000.mcap"] == len({o.track_id for f in log.frames for o in f.obstacles})


def test_a_bad_row_names_its_file_and_line_and_writes_nothing(dataset):
    src, tracks = dataset
    lines = tracks[1].read_text().splitlines()
    lines[3] = lines[3].replace(",car,", ",hovercraft,")
    tracks[1].write_text("\n".join(lines) + "\n")
    with pytest.raises(ImportDataError, match="agent_type is not one of") as err:
        import_interaction(tracks, src / "DR_TEST_Crossing.osm", src / "out")
    assert err.value.where["file"].endswith("vehicle_tracks_001.csv") and err.value.where["line"] == 4
    assert not (src / "out").exists()


def test_the_import_verb(dataset):
    src, tracks = dataset
    result = CliRunner().invoke(app, ["import", "interaction", *map(str, tracks), "--map",
                                      str(src / "DR_TEST_Crossing.osm"), "--out", str(src / "out")])
    assert result.exit_code == 0, result.output
    assert "DR_TEST_Crossing: map" in result.output and "0 repaired, 0 skipped" in result.output
    assert "DR_TEST_Crossing_001.mcap (" in result.output
