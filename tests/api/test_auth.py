from tests.api.conftest import GEOFENCE, auth


def test_missing_and_invalid_keys_get_401(app_client, areas):
    r = app_client.get("/v1/areas")
    assert r.status_code == 401 and "missing API key" in r.json()["message"]
    r = app_client.get("/v1/areas", headers=auth("fck_nothere_secret"))
    assert r.status_code == 401 and "invalid" in r.json()["message"]


def test_keys_see_only_their_areas_and_out_of_scope_looks_like_missing(app_client, keys, areas):
    names = [a["name"] for a in app_client.get("/v1/areas", headers=auth(keys["uploader"])).json()]
    assert names == ["alpha"]
    out_of_scope = app_client.get("/v1/areas/beta", headers=auth(keys["uploader"]))
    missing = app_client.get("/v1/areas/nowhere", headers=auth(keys["uploader"]))
    assert out_of_scope.status_code == missing.status_code == 404
    assert out_of_scope.json()["message"].replace("beta", "X") == missing.json()["message"].replace("nowhere", "X")


def test_roles(app_client, keys, areas):
    body = {"name": "gamma", "geofence": GEOFENCE, "origin_lat": 34.1, "origin_lon": -118.3}
    r = app_client.post("/v1/areas", headers=auth(keys["uploader"]), json=body)
    assert r.status_code == 403 and "admin" in r.json()["message"]
    r = app_client.post("/v1/areas/alpha/logs", headers=auth(keys["vehicle"]), content=b"x")
    assert r.status_code == 403
    r = app_client.post("/v1/areas/alpha/jobs", headers=auth(keys["vehicle"]), json={})
    assert r.status_code == 403
    # A vehicle reads bundles and reports only: not logs, maps or jobs.
    for path in ("/v1/areas/alpha/logs", "/v1/areas/alpha/maps", "/v1/areas/alpha/jobs"):
        assert app_client.get(path, headers=auth(keys["vehicle"])).status_code == 403, path
    assert app_client.get("/v1/areas/alpha/bundles", headers=auth(keys["vehicle"])).status_code == 200


def test_revoked_key_is_refused(app_client, keys, areas):
    from storage.api_keys import create_key, revoke_key
    from storage.db import session_scope

    with session_scope() as s:
        row, token = create_key(s, "vehicle", ["alpha"], "to revoke")
        prefix = row.prefix
    assert app_client.get("/v1/areas", headers=auth(token)).status_code == 200
    with session_scope() as s:
        revoke_key(s, prefix)
    assert app_client.get("/v1/areas", headers=auth(token)).status_code == 401


def test_area_validation_errors_are_readable(app_client, keys, areas):
    r = app_client.post("/v1/areas", headers=auth(keys["admin"]),
                        json={"name": "Bad Name", "geofence": [[0, 0]], "origin_lat": 95, "origin_lon": 0})
    assert r.status_code == 422
    msg = r.json()["message"]
    assert "name" in msg and "geofence" in msg and "origin_lat" in msg
    r = app_client.post("/v1/areas", headers=auth(keys["admin"]),
                        json={"name": "alpha", "geofence": GEOFENCE, "origin_lat": 1, "origin_lon": 1})
    assert r.status_code == 409
    # Equal topics would make every log of the area unreadable: refused at creation, and nothing is created.
    same = dict.fromkeys(("obstacles", "pose", "plan", "metadata"), "/all")
    r = app_client.post("/v1/areas", headers=auth(keys["admin"]),
                        json={"name": "same-topics", "geofence": GEOFENCE, "origin_lat": 1, "origin_lon": 1,
                              "topics": same})
    assert r.status_code == 422 and "distinct" in r.json()["message"]
    assert app_client.get("/v1/areas/same-topics", headers=auth(keys["admin"])).status_code == 404


def test_health(app_client):
    assert app_client.get("/healthz").json()["status"] == "ok"
    ready = app_client.get("/readyz")
    assert ready.status_code == 200, ready.text
    assert ready.json()["checks"] == {"database": "ok", "broker": "ok", "storage": "ok"}


def test_security_headers_and_no_cors(app_client, keys, areas):
    r = app_client.get("/v1/areas", headers={**auth(keys["admin"]), "Origin": "https://evil.example"})
    assert r.status_code == 200
    assert r.headers["x-content-type-options"] == "nosniff" and r.headers["x-frame-options"] == "DENY"
    assert r.headers["content-security-policy"] == "default-src 'none'; frame-ancestors 'none'"
    assert "access-control-allow-origin" not in r.headers
    pre = app_client.options("/v1/areas", headers={"Origin": "https://evil.example",
                                                   "Access-Control-Request-Method": "GET"})
    assert "access-control-allow-origin" not in pre.headers
    assert app_client.get("/healthz").headers["referrer-policy"] == "no-referrer"  # errors and health too
    # Only the documentation pages themselves keep the browser's default policy, not paths that start alike.
    assert "content-security-policy" not in app_client.get("/docs").headers
    for path in ("/docsx", "/docs/../v1/areas", "/redoc/anything", "/docs-private"):
        got = app_client.get(path).headers.get("content-security-policy")
        assert got == "default-src 'none'; frame-ancestors 'none'", path


def test_failed_keys_are_rate_limited_per_address(app_client, keys, areas):
    from fastapi.testclient import TestClient

    from storage.settings import get_settings

    limit = get_settings().auth_failures_per_minute
    # A client of its own address, so that other tests' addresses keep their budget.
    with TestClient(app_client.app, client=("203.0.113.7", 40000)) as attacker:
        for _ in range(limit):
            assert attacker.get("/v1/areas", headers=auth("fck_nothere_guess")).status_code == 401
        blocked = attacker.get("/v1/areas", headers=auth("fck_nothere_guess"))
        assert blocked.status_code == 429 and int(blocked.headers["retry-after"]) >= 1
        assert "too many invalid API keys" in blocked.json()["message"]
        # While blocked, even a valid key from that address waits: guesses must not be told apart.
        assert attacker.get("/v1/areas", headers=auth(keys["admin"])).status_code == 429
    # Other addresses are not affected.
    assert app_client.get("/v1/areas", headers=auth(keys["admin"])).status_code == 200
