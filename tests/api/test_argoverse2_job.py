"""Argoverse 2 scenarios, imported with `fleetcast import argoverse2`, are accepted by the API and a job
runs on them (the real app and worker)."""

from __future__ import annotations

from typer.testing import CliRunner

from api.cli.main import app
from tests.api.conftest import GEOFENCE, auth, upload_map, wait_job, wait_log
from tests.core.importers.argoverse2_fixture import CITY, write_scenario


def test_a_job_runs_on_imported_argoverse2_scenarios(app_client, keys, tmp_path):
    dirs = [write_scenario(tmp_path / "src", seed) for seed in range(3)]
    result = CliRunner().invoke(app, ["import", "argoverse2", *map(str, dirs), "--out", str(tmp_path / "out")])
    assert result.exit_code == 0, result.output
    assert f"{CITY}: map" in result.output and "3 logs" in result.output
    h = auth(keys["admin"])
    r = app_client.post("/v1/areas", headers=h, json={"name": "av2-austin", "geofence": GEOFENCE,
                                                     "origin_lat": 30.27, "origin_lon": -97.74})
    assert r.status_code == 201, r.text
    version = upload_map(app_client, keys["admin"], "av2-austin", (tmp_path / "out" / CITY / "map.json").read_bytes())
    assert version["status"] == "valid" and version["summary"]["junctions"] == 1, version
    ids = []
    for path in sorted((tmp_path / "out" / CITY / "logs").glob("*.mcap")):
        row = app_client.post(f"/v1/areas/av2-austin/logs?filename={path.name}", headers=h,
                              content=path.read_bytes()).json()
        assert wait_log(app_client, keys["admin"], "av2-austin", row["id"])["status"] == "valid", row
        ids.append(row["id"])
    job = app_client.post("/v1/areas/av2-austin/jobs", headers=h, json={
        "models": ["constant_velocity", "junction_exit"], "log_ids": ids, "eval_log_ids": ids[-1:],
        "config": {"models": {"junction_exit": {"epochs": 2, "hidden": 16, "embed": 8}}}}).json()
    finished = wait_job(app_client, keys["admin"], job["id"], timeout_s=300)
    assert finished["state"] == "succeeded", finished
    report = app_client.get(f"/v1/bundles/{finished['bundle_id']}/report", headers=h).json()
    assert {m["horizon_s"]: m["count"] for m in report["metrics"]["constant_velocity"]["overall"]}[3.0] > 5
    exits = report["metrics"]["junction_exit"]
    assert exits["model"]["count"] == exits["baseline"]["count"] > 0, exits  # 11 s scenarios: a few approaches
