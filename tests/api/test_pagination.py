"""Paged lists (api/pagination.py): a page holds at most `limit` rows and links the next; following the
links gives every row once, in order, even when rows are added between pages; a cursor that names no row
of the list, and a limit out of bounds, are refused."""

from __future__ import annotations

import httpx

from api.cli.client import FleetcastClient
from tests.api.conftest import GEOFENCE, auth


def _pages(client, key: str, url: str) -> list[list[str]]:  # noqa: ANN001 - a TestClient
    pages = []
    while url:
        r = client.get(url, headers=auth(key))
        assert r.status_code == 200, r.text
        pages.append([row["id"] for row in r.json()])
        url = httpx.Response(200, headers=r.headers, request=httpx.Request("GET", str(r.url))).links.get(
            "next", {}).get("url")
    return pages


def test_logs_page_by_limit_and_the_links_give_every_row_once(app_client, keys):
    admin = keys["admin"]
    r = app_client.post("/v1/areas", headers=auth(admin), json={
        "name": "paged", "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36})
    assert r.status_code == 201, r.text
    ids = [app_client.post("/v1/areas/paged/logs", headers=auth(admin), content=f"log {i}".encode()).json()["id"]
           for i in range(5)]
    first = app_client.get("/v1/areas/paged/logs?limit=2", headers=auth(admin))
    assert [row["id"] for row in first.json()] == ids[:2] and 'rel="next"' in first.headers["link"]

    pages = _pages(app_client, admin, "/v1/areas/paged/logs?limit=2")
    assert pages == [ids[:2], ids[2:4], ids[4:]]  # the last page has no link
    # A row added after a page was read comes on a later page, and none is repeated.
    r = app_client.get(f"/v1/areas/paged/logs?limit=2&after={ids[1]}", headers=auth(admin))
    late = app_client.post("/v1/areas/paged/logs", headers=auth(admin), content=b"late").json()["id"]
    rest = _pages(app_client, admin, f"/v1/areas/paged/logs?limit=2&after={r.json()[-1]['id']}")
    assert [row["id"] for row in r.json()] + sum(rest, []) == [*ids[2:], late]
    # The CLI's client follows the links.
    c = FleetcastClient("http://testserver", admin)
    c.http = httpx.Client(base_url="http://testserver", headers=auth(admin), transport=app_client._transport)
    assert [row["id"] for row in c.logs("paged")] == [*ids, late]


def test_a_cursor_of_another_list_and_a_limit_out_of_bounds_are_refused(app_client, keys, areas):
    admin = keys["admin"]
    app_client.post("/v1/areas", headers=auth(admin), json={
        "name": "paged-other", "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36})
    theirs = app_client.post("/v1/areas/paged-other/logs", headers=auth(admin), content=b"other").json()["id"]
    r = app_client.get(f"/v1/areas/alpha/logs?after={theirs}", headers=auth(admin))
    assert r.status_code == 400 and r.json()["error"] == "unknown_cursor", r.text
    r = app_client.get(f"/v1/areas/alpha/jobs?after={theirs}", headers=auth(admin))
    assert r.status_code == 400 and r.json()["error"] == "unknown_cursor", r.text
    for limit in (0, 1001):
        assert app_client.get(f"/v1/areas/alpha/bundles?limit={limit}", headers=auth(admin)).status_code == 422
