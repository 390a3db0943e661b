"""The failed-key limit is one budget for every API process when Redis is configured: two API processes
on one port (`fleetcast serve --api-processes 2`, Postgres and Redis) let an address send exactly the
limit of invalid keys in a minute, not the limit per process. The embedded default counts per process."""

from __future__ import annotations

import os
import subprocess
import sys

import httpx
import pytest

from tests.e2e.conftest import REDIS_URL, throwaway_database
from tests.support import free_port, stop, wait_http_ready

LIMIT = 5
REDIS_DB = 10  # of its own: flushed here


def test_two_api_processes_share_one_failed_key_budget(tmp_path):
    import redis

    broker = redis.Redis.from_url(f"{REDIS_URL}/{REDIS_DB}")
    try:
        broker.ping()
    except Exception as e:  # the production path needs the service; say so
        pytest.skip(f"needs Redis at 127.0.0.1:6379: {e}")
    broker.flushdb()
    with throwaway_database("fleetcast_limit") as database_url:
        env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
        env.update({"FLEETCAST_HOME_DIR": str(tmp_path / "home"), "FLEETCAST_DATABASE_URL": database_url,
                    "FLEETCAST_BROKER_URL": f"{REDIS_URL}/{REDIS_DB}",
                    "FLEETCAST_RESULT_BACKEND": f"{REDIS_URL}/{REDIS_DB}",
                    "FLEETCAST_AUTH_FAILURES_PER_MINUTE": str(LIMIT)})
        cli = [sys.executable, "-m", "api.cli.main"]
        port = free_port()
        subprocess.run([*cli, "migrate"], env=env, check=True, capture_output=True)
        api = subprocess.Popen([*cli, "serve", "--port", str(port), "--no-worker", "--no-migrate", "--api-processes",
                                "2"], env=env, stdout=open(tmp_path / "api.log", "wb"), stderr=subprocess.STDOUT,
                               start_new_session=True)
        try:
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
            stop(api)
            broker.flushdb()
