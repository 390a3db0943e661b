"""API tests: the app over HTTP (ASGI) with a real SQLite database, real files and a real worker
process consuming the same SQLite broker."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from tests.support import start_worker, stop, wait_for

GEOFENCE = [[-118.37, 34.13], [-118.35, 34.13], [-118.35, 34.15], [-118.37, 34.15]]


# Package scope: the worker and the app's reaper thread stop when tests/api ends, so no later suite
# (the reaper's own tests, the dashboard's) has its queued tasks taken by a worker it did not start.
@pytest.fixture(scope="package")
def app_client(test_home) -> Iterator[TestClient]:
    from api.app import app
    from storage.migrate import upgrade_to_head
    from storage.settings import get_settings

    upgrade_to_head(get_settings().database_url)
    from workers.celery_app import declare_queues

    declare_queues()
    worker = start_worker(os.environ.copy(), test_home / "api-worker.log")
    try:
        with TestClient(app) as client:
            yield client
    finally:
        stop(worker)


@pytest.fixture(scope="package")
def keys(app_client) -> dict[str, str]:
    from storage.api_keys import create_key
    from storage.db import session_scope

    made = {}
    with session_scope() as s:
        for name, role, areas in [("admin", "admin", ["*"]), ("uploader", "uploader", ["alpha"]),
                                  ("vehicle", "vehicle", ["alpha"]), ("other", "uploader", ["beta"])]:
            made[name] = create_key(s, role, areas, name)[1]
    return made


def auth(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


@pytest.fixture(scope="package")
def areas(app_client, keys) -> list[str]:
    for name in ("alpha", "beta"):
        r = app_client.post("/v1/areas", headers=auth(keys["admin"]), json={
            "name": name, "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36})
        assert r.status_code == 201, r.text
    return ["alpha", "beta"]


def wait_log(client: TestClient, key: str, area: str, log_id: str, timeout_s: float = 60) -> dict:
    def decided():
        row = client.get(f"/v1/areas/{area}/logs/{log_id}", headers=auth(key)).json()
        return row if row["status"] in ("valid", "rejected") else None

    return wait_for(decided, timeout_s, f"log {log_id} to be validated")


def wait_map(client: TestClient, key: str, area: str, version: int, timeout_s: float = 60) -> dict:
    def decided():
        row = client.get(f"/v1/areas/{area}/maps/{version}", headers=auth(key)).json()
        return row if row["status"] in ("valid", "rejected") else None

    return wait_for(decided, timeout_s, f"map version {version} to be validated")


def upload_map(client: TestClient, key: str, area: str, content: bytes | str, fmt: str | None = None,
               query: str = "") -> dict:
    """PUT the map (with extra query parameters) and wait for its validation; returns the decided version."""
    params = "&".join(p for p in (f"format={fmt}" if fmt else "", query) if p)
    r = client.put(f"/v1/areas/{area}/map" + (f"?{params}" if params else ""), headers=auth(key), content=content)
    assert r.status_code in (200, 202), r.text
    return wait_map(client, key, area, r.json()["version"])


def wait_job(client: TestClient, key: str, job_id: str, timeout_s: float = 180) -> dict:
    def done():
        job = client.get(f"/v1/jobs/{job_id}", headers=auth(key)).json()
        return job if job["state"] in ("succeeded", "failed", "cancelled") else None

    return wait_for(done, timeout_s, f"job {job_id} to finish", interval_s=0.3)
