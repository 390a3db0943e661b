"""The dashboard's auth is the API's: an API key logs in, the session cookie names the key (never the
key itself), every request re-reads the key (revoked means logged out), vehicle keys are refused, and
objects of other areas answer like missing ones."""

from __future__ import annotations

import itertools

from api.auth_limits import auth_limiter
from tests.api.conftest import auth
from tests.dashboard.conftest import AREA, OTHER_AREA, browser_for, login

_addresses = (f"10.77.0.{i}" for i in itertools.count(1))


def _pages(world) -> list[str]:  # noqa: ANN001
    job, bundle = world.job["id"], world.job["bundle_id"]
    return ["/dashboard", f"/dashboard/areas/{AREA}", f"/dashboard/jobs/{job}", f"/dashboard/bundles/{bundle}/report",
            f"/dashboard/bundles/{bundle}/plots/horizons.svg", f"/dashboard/bundles/{bundle}/plots/samples/0.png"]


def test_without_a_session_pages_redirect_to_the_login_form_and_json_answers_401(dash_app, world):
    client = browser_for(dash_app.app, next(_addresses))
    for path in _pages(world):
        r = client.get(path, follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == f"/dashboard/login?next={path}", (path, r.status_code)
    r = client.get(f"/dashboard/jobs/{world.job['id']}/progress")
    assert r.status_code == 401 and r.json()["error"] == "unauthorized"
    form = client.get("/dashboard/login?next=/dashboard/areas/x")
    assert form.status_code == 200 and 'name="key"' in form.text and 'value="/dashboard/areas/x"' in form.text


def test_login_sets_a_strict_httponly_cookie_that_does_not_hold_the_key(dash_app, world):
    client = browser_for(dash_app.app, next(_addresses))
    r = login(client, world.keys["admin"], f"/dashboard/areas/{AREA}")
    assert r.status_code == 303 and r.headers["location"] == f"/dashboard/areas/{AREA}"
    cookie = r.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and "Path=/dashboard" in cookie
    assert "Secure" not in cookie  # plain http here; over https the flag is set
    secret_part = world.keys["admin"].split("_", 2)[2]
    assert secret_part not in cookie and world.keys["admin"] not in cookie
    for path in _pages(world):
        assert client.get(path).status_code == 200, path


def test_a_tampered_or_foreign_cookie_is_no_session(dash_app, world):
    client = browser_for(dash_app.app, next(_addresses))
    login(client, world.keys["admin"])
    token = client.cookies.get("fleetcast_dashboard")
    payload, stamp, signature = token.split(".")
    forged = f"{payload[:-2]}AA.{stamp}.{signature}"
    client.cookies.clear()
    client.cookies.set("fleetcast_dashboard", forged, path="/dashboard")
    assert client.get("/dashboard", follow_redirects=False).status_code == 303


def test_a_vehicle_key_is_refused_and_gets_no_session(dash_app, world):
    client = browser_for(dash_app.app, next(_addresses))
    r = login(client, world.keys["vehicle"])
    assert r.status_code == 403 and "vehicle key cannot open the dashboard" in r.text
    assert "set-cookie" not in r.headers
    assert client.get("/dashboard", follow_redirects=False).status_code == 303


def test_a_key_sees_only_its_areas_and_the_rest_answers_like_missing(dash_app, world):
    inside, outside = browser_for(dash_app.app, next(_addresses)), browser_for(dash_app.app, next(_addresses))
    login(inside, world.keys["uploader"])
    login(outside, world.keys["outsider"])
    home = inside.get("/dashboard").text
    assert f"/dashboard/areas/{AREA}" in home and f"/dashboard/areas/{OTHER_AREA}" not in home
    outside_home = outside.get("/dashboard").text
    assert f"/dashboard/areas/{OTHER_AREA}" in outside_home and f"/dashboard/areas/{AREA}" not in outside_home
    for path in [*_pages(world)[1:], f"/dashboard/jobs/{world.job['id']}/progress"]:
        r = outside.get(path)
        missing = outside.get(path.replace(world.job["id"], "0" * 32).replace(world.job["bundle_id"], "0" * 32)
                              .replace(AREA, "no-such-area"))
        assert r.status_code == missing.status_code == 404, (path, r.status_code, missing.status_code)
        for answer in (r, missing):
            assert "not found (or not visible to this key)" in answer.text, path
        assert inside.get(path).status_code == 200, path


def test_a_revoked_key_loses_the_dashboard_at_once(dash_app, world):
    from storage.api_keys import create_key, revoke_key
    from storage.db import session_scope

    with session_scope() as s:
        row, key = create_key(s, "uploader", [AREA], "dashboard revoked")
        key_id = row.id
    client = browser_for(dash_app.app, next(_addresses))
    login(client, key)
    progress = f"/dashboard/jobs/{world.job['id']}/progress"
    assert client.get(f"/dashboard/areas/{AREA}").status_code == 200
    assert client.get(progress).status_code == 200
    with session_scope() as s:
        revoke_key(s, key_id)
    assert client.get(f"/dashboard/areas/{AREA}", follow_redirects=False).status_code == 303
    assert client.get(progress).status_code == 401
    assert login(client, key).status_code == 401  # and it cannot log in again


def test_logout_ends_the_session(dash_app, world):
    client = browser_for(dash_app.app, next(_addresses))
    login(client, world.keys["admin"])
    r = client.post("/dashboard/logout", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/dashboard/login"
    assert 'fleetcast_dashboard=""' in r.headers["set-cookie"] or "Max-Age=0" in r.headers["set-cookie"]
    assert client.get("/dashboard", follow_redirects=False).status_code == 303


def test_failed_logins_count_against_the_api_limit_for_that_address(dash_app, world):
    from storage.settings import get_settings

    address = next(_addresses)
    client = browser_for(dash_app.app, address)
    limit = get_settings().auth_failures_per_minute
    for i in range(limit):
        r = login(client, f"fck_{i:012x}_wrong")
        assert r.status_code == 401 and "invalid or revoked API key" in r.text
    assert auth_limiter(get_settings()).retry_after(address, limit) is not None
    r = login(client, world.keys["admin"])  # even the right key waits: the address is locked out
    assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
    # One limiter: the same address is locked out of the bearer API too, and other addresses are not.
    assert client.get("/v1/areas", headers=auth(world.keys["admin"])).status_code == 429
    other = browser_for(dash_app.app, next(_addresses))
    assert login(other, world.keys["admin"]).status_code == 303


def test_forms_posted_from_another_origin_and_foreign_redirects_are_refused(dash_app, world):
    client = browser_for(dash_app.app, next(_addresses))
    # "null" without fetch metadata is what a sandboxed frame on any site sends: refused (login CSRF).
    for headers in ({"Origin": "https://evil.example"}, {"Sec-Fetch-Site": "cross-site", "Origin": "null"},
                    {"Origin": "null"}):
        r = client.post("/dashboard/login", data={"key": world.keys["admin"]}, headers=headers, follow_redirects=False)
        assert r.status_code == 403 and "set-cookie" not in r.headers, headers
    # A browser's own form: fetch metadata says same-origin, and under no-referrer its Origin is "null".
    r = client.post("/dashboard/login", data={"key": world.keys["admin"]}, follow_redirects=False,
                    headers={"Sec-Fetch-Site": "same-origin", "Origin": "null"})
    assert r.status_code == 303
    # Without fetch metadata, the dashboard's own Origin (its pages send it: Referrer-Policy same-origin).
    form = client.get("/dashboard/login")
    assert form.headers["referrer-policy"] == "same-origin"
    r = client.post("/dashboard/login", data={"key": world.keys["admin"]}, follow_redirects=False,
                    headers={"Origin": str(client.base_url).rstrip("/")})
    assert r.status_code == 303
    for target in ("https://evil.example/", "//evil.example/dashboard", "/v1/areas"):
        r = login(client, world.keys["admin"], target)
        assert r.status_code == 303 and r.headers["location"] == "/dashboard", target
