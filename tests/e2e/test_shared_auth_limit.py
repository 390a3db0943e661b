"""The failed-key limit is one budget for every API process when Redis is configured: two API processes
on one port (`fleetcast serve --api-processes 2`, Postgres and Redis) let an address send exactly the
limit of invalid keys in a minute, not the limit per process. The embedded default counts per process."""

from __future__ import annotations

import os
import subprocess
import sys
import uuid

import httpx
import pytest

from tests.e2e.conftest import POSTGRES_ADMIN_URL, REDIS_URL
from tests.support import free_port, stop, wait_http_ready

LIMIT = 5
REDIS_DB = 10  # of its own: flushed here


def test_two_api_processes_share_one_failed_key_budget(tmp_path):
    import redis
    import sqlalchemy as sa

    try:
        admin = sa.create_engine(POSTGRES_ADMIN_URL, isolation_level="AUTOCOMMIT")
        with admin.connect() as c:
            c.execute(sa.text("SELECT 1"))
        redis.Redis.from_url(f"{REDIS_URL}/{REDIS_DB}").ping()
    except Exception as e:  # the production path needs the services; say which one is missing
        pytest.skip(f"needs Postgres at 127.0.0.1:5432 and Redis at 127.0.0.1:6379: {e}")
    db = f"fleetcast_limit_{uuid.uuid4().hex[:10]}"
    with admin.connect() as c:
        c.execute(sa.text(f'CREATE DATABASE "{db}"'))
    redis.Redis.from_url(f"{REDIS_URL}/{REDIS_DB}").flushdb()
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env.update({"FLEETCAST_HOME_DIR": str(tmp_path / "home"),
                "FLEETCAST_DATABASE_URL": f"postgresql+psycopg2://postgres@127.0.0.1:5432/{db}",
                "FLEETCAST_BROKER_URL": f"{REDIS_URL}/{REDIS_DB}",
                "FLEETCAST_RESULT_BACKEND": f"{REDIS_URL}/{REDIS_DB}",
                "FLEETCAST_AUTH_FAILURES_PER_MINUTE": str(LIMIT)})
    cli = [sys.executable, "-m", "api.cli.main"]
    port = free_port()
    api = None
    try:
        subprocess.run([*cli, "migrate"], env=env, check=True, capture_output=True)
        api = subprocess.Popen([*cli, "serve", "--port", str(port), "--no-worker", "--no-migrate", "--api-processes",
                                "2"], env=env, stdout=open(tmp_path / "api.log", "wb"), stderr=subprocess.STDOUT,
                               start_new_session=True)
        url = f"http://127.0.0.1:{port}"
        wait_http_ready(url, api, tmp_path / "api.log")
        statuses = []
        for i in range(3 * LIMIT):
            # A new connection each time, so that both processes take some of them.
            with httpx.Client(base_url=url) as c:
                r = c.get("/v1/areas", headers={"Authorization": f"Bearer fck_{i:012x}_wrong"})
                statuses.append(r.status_code)
        assert statuses.count(401) == LIMIT, statuses
        assert statuses[LIMIT:] == [429] * (2 * LIMIT), statuses
    finally:
        if api is not None:
            stop(api)
        admin.dispose()
        with sa.create_engine(POSTGRES_ADMIN_URL, isolation_level="AUTOCOMMIT").connect() as c:
            c.execute(sa.text(f'DROP DATABASE IF EXISTS "{db}" WITH (FORCE)'))
        redis.Redis.from_url(f"{REDIS_URL}/{REDIS_DB}").flushdb()
