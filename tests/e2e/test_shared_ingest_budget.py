"""The ingest budget is one bucket in Redis for every API process of a host (or every host that names the
same scope): two limiters, as two processes would hold, take from one budget, another scope from its own,
and a process whose Redis is down keeps its even share. On the running service, two API processes on one
port (`fleetcast serve --api-processes 2`, Postgres and Redis) both take from the bucket, and uploads
through both together are paced at the host's budget, not twice it."""

from __future__ import annotations

import asyncio
import os
import subprocess
import sys
import time
import uuid
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from api.services.ingest_limit import BURST_S, MB, IngestLimiter, RedisIngestLimiter
from tests.e2e.conftest import REDIS_URL, throwaway_database
from tests.support import free_port, stop, wait_http_ready

REDIS_DB = 12  # of its own; the keys are named per test and removed after it
GEOFENCE = [[-118.37, 34.13], [-118.35, 34.13], [-118.35, 34.15], [-118.37, 34.15]]


def _redis():  # noqa: ANN202
    import redis

    client = redis.Redis.from_url(f"{REDIS_URL}/{REDIS_DB}")
    try:
        client.ping()
    except Exception as e:  # the production path needs the service; say so
        pytest.skip(f"needs Redis at 127.0.0.1:6379: {e}")
    return client


def test_limiters_with_one_scope_take_from_one_budget_and_another_scope_has_its_own() -> None:
    client = _redis()
    scope = f"test-{uuid.uuid4().hex[:8]}"
    url = f"{REDIS_URL}/{REDIS_DB}"
    a, b = (RedisIngestLimiter(url, 10.0, scope, IngestLimiter(5.0)) for _ in range(2))
    other = RedisIngestLimiter(url, 10.0, scope + "-other", IngestLimiter(5.0))
    try:
        # 5 MB at 10 MB/s is 0.5 s of budget, a quarter of a second of it within the burst.
        assert a.reserve(5 * MB) == pytest.approx(0.5 - BURST_S, abs=0.05)
        assert b.reserve(5 * MB) == pytest.approx(1.0 - BURST_S, abs=0.05)  # behind a's debt
        assert other.reserve(5 * MB) == pytest.approx(0.5 - BURST_S, abs=0.05)
        assert 0 < client.pttl(RedisIngestLimiter.PREFIX + scope) <= 2000  # the key goes once the debt is paid
    finally:
        client.delete(RedisIngestLimiter.PREFIX + scope, RedisIngestLimiter.PREFIX + scope + "-other")


def test_a_process_whose_redis_is_down_keeps_its_even_share(caplog) -> None:  # noqa: ANN001
    share = IngestLimiter(2.0)
    down = RedisIngestLimiter(f"redis://127.0.0.1:{free_port()}/0", 4.0, "down", share)
    waits = [down.reserve(MB) for _ in range(3)]  # the share: a 0.5 MB burst, then 0.5 s a MB
    assert waits == pytest.approx([0.25, 0.75, 1.25], abs=0.05)
    assert "falls back to this process's share" in caplog.text
    asyncio.run(down.take(0))  # and the async path takes the same way, without raising


def test_two_api_processes_share_one_ingest_budget(tmp_path):
    client = _redis()
    scope = f"test-{uuid.uuid4().hex[:8]}"
    budget_mb_s, uploads, size = 4.0, 8, 1_500_000
    with throwaway_database("fleetcast_ingest") as database_url:
        env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
        env.update({"FLEETCAST_HOME_DIR": str(tmp_path / "home"), "FLEETCAST_DATABASE_URL": database_url,
                    "FLEETCAST_BROKER_URL": f"{REDIS_URL}/{REDIS_DB}",
                    "FLEETCAST_RESULT_BACKEND": f"{REDIS_URL}/{REDIS_DB}",
                    "FLEETCAST_INGEST_MB_PER_S": str(budget_mb_s), "FLEETCAST_INGEST_BUDGET_SCOPE": scope})
        cli = [sys.executable, "-m", "api.cli.main"]
        port = free_port()
        subprocess.run([*cli, "migrate"], env=env, check=True, capture_output=True)
        key = subprocess.run([*cli, "keys", "create", "--role", "admin", "--areas", "*"], env=env, check=True,
                             capture_output=True, text=True).stdout.strip().split()[-1]
        api = subprocess.Popen([*cli, "serve", "--port", str(port), "--no-worker", "--no-migrate", "--api-processes",
                                "2"], env=env, stdout=open(tmp_path / "api.log", "wb"), stderr=subprocess.STDOUT,
                               start_new_session=True)
        try:
            url, headers = f"http://127.0.0.1:{port}", {"Authorization": f"Bearer {key}"}
            wait_http_ready(url, api, tmp_path / "api.log")
            httpx.post(f"{url}/v1/areas", headers=headers, json={
                "name": "ingest", "geofence": GEOFENCE, "origin_lat": 34.14, "origin_lon": -118.36}).raise_for_status()

            def upload(i: int) -> int:
                with httpx.Client(base_url=url, headers=headers, timeout=60) as c:  # a connection each
                    return c.post("/v1/areas/ingest/logs", content=os.urandom(size)).status_code

            t0 = time.monotonic()
            with ThreadPoolExecutor(uploads) as pool:
                statuses = list(pool.map(upload, range(uploads)))
            elapsed = time.monotonic() - t0
            assert statuses == [201] * uploads, statuses
            # One bucket: the bytes of all uploads together, less one burst, at the host's budget. Two
            # buckets (a process each) would take half that: the bound is from below, so a slow machine
            # cannot fail it.
            floor = (uploads * size / MB - budget_mb_s * BURST_S) / budget_mb_s
            assert elapsed >= 0.95 * floor, (elapsed, floor)
            takers = {c["name"] for c in client.client_list() if c["name"].startswith("fleetcast-ingest:")}
            assert len(takers) == 2, takers  # both API processes took from it
        finally:
            stop(api)
            client.delete(RedisIngestLimiter.PREFIX + scope)
