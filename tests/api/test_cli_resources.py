"""The CLI's resource verbs (areas, maps, logs, jobs) against the real app and worker: what the README's
walkthrough does without curl, in tables for people and in the API's JSON for scripts."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from api.cli import client_cmds, resource_cmds
from api.cli.client import FleetcastClient
from api.cli.main import app
from api.cli.resource_cmds import CliInputError, parse_geofence
from core.models.registry import BASELINES
from tests.api.conftest import auth
from tests.api.test_maps import SIMPLE_MAP
from tests.core.maps.osm_fixture import build_osm
from tests.core.maps.test_lanelet2_tolerant import SPLIT_NODES, SPLIT_RELATIONS, SPLIT_WAYS
from tests.support import straight_line_log

RING = "-118.37,34.13 -118.35,34.13 -118.35,34.15 -118.37,34.15"


@pytest.fixture
def cli(app_client: TestClient, keys, monkeypatch):
    """Run a verb as the admin key, in-process, over the same app the worker serves."""
    def make(url, key) -> FleetcastClient:
        c = FleetcastClient("http://testserver", keys["admin"])
        c.http = TestClient(app_client.app, headers=auth(keys["admin"]))
        return c

    monkeypatch.setattr(resource_cmds, "client", make)
    monkeypatch.setattr(client_cmds, "client", make)
    monkeypatch.setattr(resource_cmds.console, "width", 200)
    runner = CliRunner()

    def run(*args: str, code: int = 0):
        result = runner.invoke(app, list(args))
        assert result.exit_code == code, (result.output, result.exception)
        return result

    return run


def test_geofence_text_and_geojson(tmp_path):
    assert parse_geofence("1,2 3,4;5,6", None) == [[1, 2], [3, 4], [5, 6]]
    doc = {"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": {
        "type": "Polygon", "coordinates": [[[1, 2, 0], [3, 4, 0], [5, 6, 0], [1, 2, 0]]]}}]}
    (tmp_path / "area.geojson").write_text(json.dumps(doc))
    assert parse_geofence(None, tmp_path / "area.geojson") == [[1, 2], [3, 4], [5, 6], [1, 2]]
    (tmp_path / "line.geojson").write_text(json.dumps({"type": "LineString", "coordinates": [[1, 2], [3, 4]]}))
    with pytest.raises(CliInputError, match="one GeoJSON Polygon"):
        parse_geofence(None, tmp_path / "line.geojson")
    with pytest.raises(CliInputError, match="LON,LAT pairs"):
        parse_geofence("1,2,3 4,5", None)
    with pytest.raises(CliInputError, match="not both or neither"):
        parse_geofence(None, None)


def test_area_map_logs_and_jobs_without_curl(cli, tmp_path):
    # An area: the origin defaults to the geofence's centre.
    out = cli("areas", "create", "cli-walk", "--geofence", RING, "--description", "walkthrough").output
    assert "area cli-walk created" in out and "fleetcast maps put cli-walk" in out
    area = json.loads(cli("areas", "show", "cli-walk", "--json").output)
    assert area["origin_lat"] == pytest.approx(34.14) and area["origin_lon"] == pytest.approx(-118.36)
    assert area["maps"] == [] and area["log_counts"] == {}
    assert "cli-walk" in cli("areas").output  # the group's default is the list
    names = [a["name"] for a in json.loads(cli("areas", "list", "--json").output)]
    assert "cli-walk" in names
    # A bad geofence changes nothing.
    bad = cli("areas", "create", "cli-bad", "--geofence", "1,2 3", code=1)
    assert isinstance(bad.exception, CliInputError)
    assert "cli-bad" not in [a["name"] for a in json.loads(cli("areas", "list", "--json").output)]

    # Maps: a valid version, then a rejected one that exits 1 with its reason and leaves the first in use.
    (tmp_path / "map.json").write_text(json.dumps(SIMPLE_MAP))
    assert "v1 valid (fleetcast-json)" in cli("maps", "put", "cli-walk", str(tmp_path / "map.json")).output
    broken = json.loads(json.dumps(SIMPLE_MAP))
    broken["lanes"][0]["successors"] = ["zzz"]
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    rejected = json.loads(cli("maps", "put", "cli-walk", str(tmp_path / "broken.json"), "--json", code=1).output)
    assert rejected["status"] == "rejected" and "zzz" in rejected["reason"]
    assert [m["status"] for m in json.loads(cli("maps", "list", "cli-walk", "--json").output)] == ["valid", "rejected"]
    assert "zzz" in cli("maps", "show", "cli-walk", "2").output
    shown = cli("areas", "show", "cli-walk").output
    assert "map used by jobs: v1 valid" in shown and "newest upload: v2 rejected" in shown

    # Logs: three valid ones and one that is not MCAP, listed with its reason.
    logs = [straight_line_log(tmp_path / f"walk-{i}.mcap", n_tracks=3 + i, seconds=14.0, road_test_id=f"rt-walk-{i}")
            for i in range(3)]
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file at all")
    cli("upload", "cli-walk", *map(str, logs), str(tmp_path / "junk.mcap"))
    rows = json.loads(cli("logs", "list", "cli-walk", "--status", "rejected", "--json").output)
    assert [r["filename"] for r in rows] == ["junk.mcap"] and rows[0]["reason"]
    table = cli("logs", "list", "cli-walk").output
    assert "junk.mcap" in table and "walk-0.mcap" in table and "rejected" in table
    assert rows[0]["reason"][:20] in cli("logs", "show", "cli-walk", rows[0]["id"]).output
    assert json.loads(cli("areas", "show", "cli-walk", "--json").output)["log_counts"] == {"valid": 3, "rejected": 1}
    cli("logs", "list", "cli-walk", "--status", "lost", code=2)
    assert "cli-walk: logs validating: none" in cli("logs", "list", "cli-walk", "--status", "validating").output

    # Jobs: one followed to success, one cancelled and retried to success.
    models = [arg for name in BASELINES for arg in ("--model", name)]
    done = json.loads(cli("jobs", "start", "cli-walk", *models, "--json").output)
    assert done["state"] == "succeeded" and done["bundle_id"]
    queued = json.loads(cli("jobs", "start", "cli-walk", *models, "--no-follow", "--json").output)
    assert json.loads(cli("jobs", "cancel", queued["id"], "--json").output)["state"] == "cancelled"
    assert "only queued or running" in str(cli("jobs", "cancel", queued["id"], code=1).exception)
    listed = json.loads(cli("jobs", "list", "cli-walk", "--json").output)
    assert [j["id"] for j in listed] == [queued["id"], done["id"]] and listed[0]["state"] == "cancelled"
    retried = json.loads(cli("jobs", "retry", queued["id"], "--follow", "--json").output)
    assert retried["state"] == "succeeded" and retried["run"] == 2
    assert queued["id"] in cli("jobs", "list", "cli-walk").output


def test_maps_put_lists_what_a_tolerant_import_did_and_strict_refuses_it(cli, tmp_path):
    cli("areas", "create", "cli-l2", "--geofence", RING)
    osm = tmp_path / "split.osm"
    osm.write_bytes(build_osm(nodes=SPLIT_NODES, ways=SPLIT_WAYS, relations=SPLIT_RELATIONS))
    refused = cli("maps", "put", "cli-l2", str(osm), "--strict", code=1).output
    assert "rejected" in refused and "exactly one left bound way" in refused
    out = cli("maps", "put", "cli-l2", str(osm)).output
    assert "v2 valid (lanelet2)" in out and "2 repaired, 1 skipped" in out
    assert "repaired lanelet A: left bound joined from ways B1, B2" in out
    assert "skipped lanelet Z: the left bound's ways do not chain end to end" in out
    assert "skipped lanelet Z" in cli("maps", "show", "cli-l2", "2").output
