"""Dashboard tests against the real app (FastAPI's TestClient), a real SQLite database, real files and
a real worker process; the browser test starts `fleetcast serve` of its own (test_browser.py)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from fastapi.testclient import TestClient

from tests.dashboard.world import finished_job, make_area, start_job, upload_logs
from tests.support import start_worker, stop

AREA, OTHER_AREA = "dash-main", "dash-other"


@dataclass
class World:
    keys: dict[str, str]
    key_ids: dict[str, str]
    valid_logs: list[str]
    rejected_log: str
    job: dict


@pytest.fixture(scope="session")
def dash_app(test_home) -> Iterator[TestClient]:
    from api.app import app
    from storage.migrate import upgrade_to_head
    from storage.settings import get_settings
    from workers.celery_app import declare_queues

    upgrade_to_head(get_settings().database_url)
    declare_queues()
    with TestClient(app) as client:
        yield client


@pytest.fixture(scope="session")
def world(dash_app, test_home, tmp_path_factory) -> World:
    """Keys, two areas, logs and one finished job. The worker runs only while this is built: the tests
    only read, and a second worker kept alive beside tests/api's would take that suite's tasks (its
    log test reads its own worker's log)."""
    from storage.api_keys import create_key
    from storage.db import session_scope

    keys, ids = {}, {}
    with session_scope() as s:
        for name, role, areas in [("admin", "admin", ["*"]), ("uploader", "uploader", [AREA]),
                                  ("outsider", "uploader", [OTHER_AREA]), ("vehicle", "vehicle", [AREA])]:
            row, keys[name] = create_key(s, role, areas, f"dashboard {name}")
            ids[name] = row.id
    tmp = tmp_path_factory.mktemp("dashboard")
    worker = start_worker(os.environ.copy(), test_home / "dashboard-worker.log")
    try:
        make_area(dash_app, keys["admin"], AREA, tmp)
        make_area(dash_app, keys["admin"], OTHER_AREA, tmp, with_map=False)
        valid, rejected = upload_logs(dash_app, keys["uploader"], AREA, tmp)
        job = finished_job(dash_app, keys["uploader"], start_job(dash_app, keys["uploader"], AREA, valid))
    finally:
        stop(worker)
    return World(keys, ids, valid, rejected, job)


def browser_for(app, address: str) -> TestClient:  # noqa: ANN001 - the FastAPI app
    """A client of its own (own cookies, own client address, so its failed logins count for it alone)."""
    return TestClient(app, client=(address, 50000))


def login(client: TestClient, key: str, next_path: str = "/dashboard"):  # noqa: ANN201 - a Response
    return client.post("/dashboard/login", data={"key": key, "next": next_path}, follow_redirects=False)
