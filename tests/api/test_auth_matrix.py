"""Every endpoint of the OpenAPI document × every role × a key in scope and one out of scope, against
real objects (an area with a map, logs, a finished job and its bundle). The policy below is the
contract: an endpoint missing from it fails the test, so a new route cannot ship without a decision.

- allowed, in scope: anything but 401, 403, 404 and 5xx (an action may still be refused on its merits:
  422, 409);
- allowed, out of scope: 404, exactly like a missing area or object;
- role not allowed: 403, or 404 where the route hides the object from that role (jobs from vehicles);
- no key: 401 everywhere but the public health checks.
"""

from __future__ import annotations

import base64
import itertools
import json
import tempfile
from pathlib import Path

import pytest

from core.models.registry import BASELINES
from tests.api.conftest import GEOFENCE, auth, upload_map, wait_job, wait_log
from tests.api.test_maps import SIMPLE_MAP
from tests.support import straight_line_log

ALL = ("admin", "uploader", "vehicle")
STAFF = ("admin", "uploader")
# (method, path) → (roles allowed, status for the other roles)
POLICY: dict[tuple[str, str], tuple[tuple[str, ...], int]] = {
    ("GET", "/healthz"): (ALL, 200),
    ("GET", "/readyz"): (ALL, 200),
    ("GET", "/metrics"): (("admin",), 403),
    ("POST", "/v1/areas"): (("admin",), 403),
    ("GET", "/v1/areas"): (ALL, 403),
    ("GET", "/v1/areas/{area}"): (ALL, 403),
    ("PATCH", "/v1/areas/{area}"): (("admin",), 403),
    ("DELETE", "/v1/areas/{area}"): (("admin",), 403),
    ("GET", "/v1/areas/{area}/maps"): (STAFF, 403),
    ("GET", "/v1/areas/{area}/maps/{version}"): (STAFF, 403),
    ("GET", "/v1/areas/{area}/maps/{version}/lane-graph"): (STAFF, 403),
    ("PUT", "/v1/areas/{area}/map"): (STAFF, 403),
    ("POST", "/v1/areas/{area}/logs"): (STAFF, 403),
    ("GET", "/v1/areas/{area}/logs"): (STAFF, 403),
    ("GET", "/v1/areas/{area}/logs/{log_id}"): (STAFF, 403),
    ("DELETE", "/v1/areas/{area}/logs/{log_id}"): (STAFF, 403),
    ("OPTIONS", "/v1/areas/{area}/uploads"): (ALL, 204),
    ("POST", "/v1/areas/{area}/uploads"): (STAFF, 403),
    ("HEAD", "/v1/areas/{area}/uploads/{upload_id}"): (STAFF, 403),
    ("PATCH", "/v1/areas/{area}/uploads/{upload_id}"): (STAFF, 403),
    ("DELETE", "/v1/areas/{area}/uploads/{upload_id}"): (STAFF, 403),
    ("GET", "/v1/areas/{area}/uploads/{upload_id}"): (STAFF, 403),
    ("POST", "/v1/areas/{area}/uploads/direct"): (STAFF, 403),
    ("GET", "/v1/areas/{area}/uploads/{upload_id}/parts"): (STAFF, 403),
    ("POST", "/v1/areas/{area}/uploads/{upload_id}/complete"): (STAFF, 403),
    ("GET", "/v1/bundles/{bundle_id}/archive"): (ALL, 403),
    ("GET", "/v1/bundles/{bundle_id}/report"): (ALL, 403),
    ("GET", "/v1/areas/{area}/bundles"): (ALL, 403),
    ("GET", "/v1/areas/{area}/bundles/latest"): (ALL, 403),
    ("GET", "/v1/areas/{area}/bundles/channels"): (ALL, 403),
    ("POST", "/v1/areas/{area}/bundles/{bundle_id}/promote"): (("admin",), 403),
    ("POST", "/v1/areas/{area}/bundles/rollback"): (("admin",), 403),
    ("GET", "/v1/areas/{area}/bundles/by-sha256/{sha256}"): (ALL, 403),
    ("GET", "/v1/signing-keys"): (ALL, 403),
    ("GET", "/v1/signing-keys/rotations"): (ALL, 403),
    ("POST", "/v1/areas/{area}/jobs"): (STAFF, 403),
    ("GET", "/v1/areas/{area}/jobs"): (STAFF, 403),
    ("GET", "/v1/jobs/{job_id}"): (STAFF, 404),
    ("POST", "/v1/jobs/{job_id}/cancel"): (STAFF, 404),
    ("POST", "/v1/jobs/{job_id}/retry"): (STAFF, 404),
}
# tus discovery (the protocol's version and extensions) is the same for every area and needs no key.
PUBLIC = {("GET", "/healthz"), ("GET", "/readyz"), ("OPTIONS", "/v1/areas/{area}/uploads")}
# Routes that name no area or object: scope does not apply.
UNSCOPED = {("GET", "/metrics"), ("POST", "/v1/areas"), ("GET", "/v1/areas"), ("GET", "/v1/signing-keys"),
            ("GET", "/v1/signing-keys/rotations")} | PUBLIC
_names = itertools.count()


@pytest.fixture(scope="module")
def world(app_client, keys, tmp_path_factory):
    from storage.api_keys import create_key
    from storage.db import session_scope

    admin = keys["admin"]
    r = app_client.post("/v1/areas", headers=auth(admin), json={
        "name": "matrix", "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36})
    assert r.status_code == 201, r.text
    with session_scope() as s:
        made = {f"{role}_{scope}": create_key(s, role, [area], f"matrix {role} {scope}")[1]
                for role in ("uploader", "vehicle") for scope, area in (("in", "matrix"), ("out", "alpha"))}
    made["admin_in"] = admin
    assert upload_map(app_client, admin, "matrix", json.dumps(SIMPLE_MAP))["status"] == "valid"
    d = tmp_path_factory.mktemp("matrix")
    logs = []
    for i in range(2):
        path = straight_line_log(d / f"m{i}.mcap", n_tracks=3, seconds=10.0, road_test_id=f"rt-matrix-{i}")
        r = app_client.post("/v1/areas/matrix/logs", headers=auth(admin), content=path.read_bytes())
        assert wait_log(app_client, admin, "matrix", r.json()["id"])["status"] == "valid"
        logs.append(r.json()["id"])
    r = app_client.post("/v1/areas/matrix/jobs", headers=auth(admin), json={
        "log_ids": logs, "eval_log_ids": logs[1:], "models": list(BASELINES)})
    job = wait_job(app_client, admin, r.json()["id"])
    assert job["state"] == "succeeded", job
    bundle = app_client.get(f"/v1/bundles/{job['bundle_id']}/report", headers=auth(admin))
    assert bundle.status_code == 200
    sha = app_client.get("/v1/areas/matrix/bundles", headers=auth(admin)).json()[0]["sha256"]
    upload = app_client.post("/v1/areas/matrix/uploads", headers={**auth(admin), "Tus-Resumable": "1.0.0",
                                                                  "Upload-Length": "100",
                                                                  "Upload-Metadata": "sha256 " + base64.b64encode(
                                                                      b"b" * 64).decode()})
    assert upload.status_code == 201, upload.text
    values = {"area": "matrix", "version": "1", "log_id": logs[0], "bundle_id": job["bundle_id"], "sha256": sha,
              "job_id": job["id"], "upload_id": upload.headers["Location"].rsplit("/", 1)[1]}
    log_bytes = straight_line_log(d / "extra.mcap", n_tracks=2, seconds=6.0, road_test_id="rt-matrix-x").read_bytes()
    return made, values, log_bytes


def _body(method: str, path: str, log_bytes: bytes) -> dict:
    if (method, path) == ("POST", "/v1/areas"):
        return {"json": {"name": f"matrix-new-{next(_names)}", "geofence": GEOFENCE, "origin_lat": 34.1,
                         "origin_lon": -118.3}}
    if path.endswith("/map"):
        return {"content": json.dumps(SIMPLE_MAP)}
    if path.endswith("/uploads/direct"):
        return {"json": {"size_bytes": 100, "sha256": "c" * 64}}
    if path.endswith("/logs") and method == "POST":
        return {"content": log_bytes}
    if path.endswith("/jobs") and method == "POST":
        # Refused on its merits (422) once authorised: an empty body would start a full default job.
        return {"json": {"models": ["no-such-model"]}}
    if method == "PATCH":
        return {"json": {"description": "auth matrix"}}
    if path.endswith(("/promote", "/rollback")):
        return {"json": {"reason": "auth matrix"}}
    return {}


def _fresh_log(app_client, admin: str) -> str:  # noqa: ANN001 - a TestClient
    """A log of its own for each deletion, so that every role deletes something that exists."""
    path = straight_line_log(Path(tempfile.mkdtemp()) / "d.mcap", n_tracks=1, seconds=3.0,
                             road_test_id=f"rt-delete-{next(_names)}")
    return app_client.post("/v1/areas/matrix/logs", headers=auth(admin), content=path.read_bytes()).json()["id"]


def _fresh_area(app_client, admin: str) -> str:  # noqa: ANN001 - a TestClient
    """An area of its own for the admin's deletion; the other roles are refused the shared one."""
    name = f"matrix-delete-{next(_names)}"
    r = app_client.post("/v1/areas", headers=auth(admin), json={
        "name": name, "geofence": [[0, 0], [0.01, 0], [0.01, 0.01]], "origin_lat": 0.005, "origin_lon": 0.005})
    assert r.status_code == 201, r.text
    return name


def test_every_endpoint_has_a_policy(app_client):
    ops = {(m.upper(), p) for p, item in app_client.app.openapi()["paths"].items() for m in item}
    assert ops == set(POLICY), {"without a policy": ops - set(POLICY), "gone": set(POLICY) - ops}


@pytest.mark.parametrize("method,path", sorted(POLICY))
def test_role_and_scope(app_client, world, method, path):
    keys, values, log_bytes = world
    url = path.format(**values)
    allowed, refused = POLICY[(method, path)]
    if (method, path) not in PUBLIC:
        r = app_client.request(method, url, **_body(method, path, log_bytes))
        assert r.status_code == 401, (url, r.status_code, r.text[:200])
    for role in ALL:
        for scope in ("in", "out"):
            if role == "admin" and scope == "out":
                continue  # an admin key sees every area
            if (method, path) == ("DELETE", "/v1/areas/{area}/logs/{log_id}"):
                url = path.format(**{**values, "log_id": _fresh_log(app_client, keys["admin_in"])})
            if (method, path) == ("DELETE", "/v1/areas/{area}") and role == "admin":
                url = path.format(**{**values, "area": _fresh_area(app_client, keys["admin_in"])})
            r = app_client.request(method, url, headers=auth(keys[f"{role}_{scope}"]),
                                   **_body(method, path, log_bytes))
            got = (role, scope, method, url, r.status_code, r.text[:200])
            if role not in allowed:
                expected = (refused,) if scope == "in" or (method, path) in UNSCOPED else (refused, 404)
                assert r.status_code in expected, got
            elif scope == "out" and (method, path) not in UNSCOPED:
                assert r.status_code == 404, got
            else:
                assert r.status_code < 500 and r.status_code not in (401, 403, 404), got
