"""Deleting a whole area on the running service, embedded and production: refused while one of its jobs
is queued, then gone for every caller at once, and a worker removes every blob and row of it (logs, the
map, an unfinished upload's parts, the job's models and reports, the bundle) while another area's log of
the same content keeps its blob and feature tables. The name can then be used again, for an empty area."""

from __future__ import annotations

import base64
import hashlib
import json
import subprocess
import sys

import pytest

from api.cli.client import ClientError, FleetcastClient
from api.cli.resumable_client import TUS
from tests.e2e.test_log_deletion import GEOFENCE, _keys
from tests.support import straight_line_log, wait_for

MAP = {"format_version": 1, "lanes": [
    {"id": "a", "centerline": [[0, 0], [50, 0]], "width_m": 3.5, "successors": ["b"]},
    {"id": "b", "centerline": [[50, 0], [100, 0]], "width_m": 3.5, "predecessors": ["a"]}]}


def _area(c: FleetcastClient, name: str) -> dict:
    return c.post("/v1/areas", {"name": name, "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36})


def _finished(c: FleetcastClient, job_id: str) -> dict:
    return wait_for(lambda: (j := c.get(f"/v1/jobs/{job_id}"))["state"] in ("succeeded", "failed", "cancelled")
                    and j, 300, "the job", interval_s=0.5)


def _unfinished_upload(c: FleetcastClient, area: str, data: bytes) -> str:
    """A tus upload with its first part stored and the rest never sent."""
    meta = f"sha256 {base64.b64encode(hashlib.sha256(data).hexdigest().encode()).decode()}"
    created = c._check(c.http.post(f"/v1/areas/{area}/uploads", headers={
        **TUS, "Upload-Length": str(len(data)), "Upload-Metadata": meta}), ok=(201,))
    location = created.headers["Location"]
    c._check(c.http.patch(location, content=data[:4096], headers={
        **TUS, "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"}), ok=(204,))
    return location.rstrip("/").rsplit("/", 1)[-1]


def test_a_deleted_area_takes_everything_of_it_and_leaves_what_another_area_shares(service, tmp_path):
    c = FleetcastClient(service.url, service.key)
    gone_id, kept_id = _area(c, "gone")["id"], _area(c, "kept")["id"]
    shared = straight_line_log(tmp_path / "shared.mcap", n_tracks=3, seconds=10.0, road_test_id="rt-shared")
    own = straight_line_log(tmp_path / "own.mcap", n_tracks=3, seconds=10.0, road_test_id="rt-own")
    other = straight_line_log(tmp_path / "other.mcap", n_tracks=3, seconds=10.0, road_test_id="rt-other")
    logs = [c.upload_log("gone", shared), c.upload_log("gone", own), c.upload_log("kept", shared),
            c.upload_log("kept", other)]
    for area, row in zip(("gone", "gone", "kept", "kept"), logs, strict=True):
        assert wait_for(lambda a=area, r=row: c.get(f"/v1/areas/{a}/logs/{r['id']}")["status"] == "valid", 60, "log")
    job = c.post("/v1/areas/gone/jobs", {"log_ids": [r["id"] for r in logs[:2]], "eval_log_ids": [logs[1]["id"]],
                                         "models": ["constant_velocity"]})
    job = _finished(c, job["id"])
    assert job["state"] == "succeeded" and job["bundle_id"], job
    kept_job = c.post("/v1/areas/kept/jobs", {"log_ids": [logs[2]["id"], logs[3]["id"]],
                                              "eval_log_ids": [logs[3]["id"]], "models": ["constant_velocity"]})
    assert _finished(c, kept_job["id"])["state"] == "succeeded"
    # A queued job of the area refuses its deletion, and nothing of it changes. (It reuses the first
    # job's outputs: it writes nothing new while its cancellation lands.)
    queued = c.post("/v1/areas/gone/jobs", {"log_ids": [r["id"] for r in logs[:2]], "eval_log_ids": [logs[1]["id"]],
                                            "models": ["constant_velocity"]})
    refused = c.http.delete("/v1/areas/gone")
    assert refused.status_code == 409 and refused.json()["error"] == "area_in_use", refused.text
    assert queued["id"] in refused.text
    c.post(f"/v1/jobs/{queued['id']}/cancel")
    _finished(c, queued["id"])
    assert c.get("/v1/areas/gone")["id"] == gone_id

    (tmp_path / "map.json").write_text(json.dumps(MAP))
    assert c.upload_map("gone", tmp_path / "map.json")["status"] == "valid"
    partial = straight_line_log(tmp_path / "partial.mcap", n_tracks=3, seconds=10.0, road_test_id="rt-partial")
    upload_id = _unfinished_upload(c, "gone", partial.read_bytes())

    before = set(_keys(service))
    own_sha, shared_sha = logs[1]["sha256"], logs[0]["sha256"]
    assert any(k.startswith(f"uploads/{upload_id}/") for k in before)
    assert any(k.startswith(f"bundles/{gone_id}/") for k in before)
    assert any(k.startswith(f"maps/{gone_id}/") for k in before)
    assert any(k.startswith("features/") and own_sha in k for k in before)
    kept_keys = {k for k in before if k.startswith((f"logs/{kept_id}/", f"bundles/{kept_id}/"))
                 or (k.startswith("features/") and shared_sha in k)}

    env = {**service.env, "FLEETCAST_URL": service.url, "FLEETCAST_API_KEY": service.key}
    done = subprocess.run([sys.executable, "-m", "api.cli.main", "areas", "delete", "gone", "--yes"],
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and f"deleting area gone ({gone_id})" in done.stdout, done.stdout + done.stderr
    # Gone for every caller at once, whatever the worker has removed so far.
    with pytest.raises(ClientError, match="404"):
        c.get("/v1/areas/gone")
    with pytest.raises(ClientError, match="404"):
        c.get(f"/v1/jobs/{job['id']}")
    with pytest.raises(ClientError, match="404"):
        c.get(f"/v1/bundles/{job['bundle_id']}/report")
    assert c.http.delete("/v1/areas/gone").status_code == 404

    def purged() -> bool:
        keys = set(_keys(service))
        return not [k for k in keys if gone_id in k or upload_id in k or (own_sha in k)] and keys
    keys = wait_for(purged, 120, "the area's blobs to be removed", interval_s=0.5)
    assert kept_keys <= keys  # the other area's log, bundle and the feature tables of the shared content
    assert keys <= before  # nothing new, and the gone area's job outputs (models, reports) went with it
    kept_outputs = {k for k in keys if k.startswith(("models/", "reports/"))}
    assert kept_outputs and kept_outputs < {k for k in before if k.startswith(("models/", "reports/"))}
    assert c.get(f"/v1/jobs/{kept_job['id']}")["state"] == "succeeded"

    # Every row went too: the name makes a new, empty area once the worker is done.
    again = wait_for(lambda: _recreated(c), 60, "the name to be free again")
    assert again["id"] != gone_id
    assert c.logs("gone") == [] and c.jobs("gone") == [] and c.get("/v1/areas/gone/bundles") == []
    assert c.get("/v1/areas/gone/maps") == []


def _recreated(c: FleetcastClient) -> dict | None:
    try:
        return _area(c, "gone")
    except ClientError as e:
        if e.status == 409 and e.error == "area_deleting":
            return None
        raise
