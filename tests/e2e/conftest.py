"""End-to-end environments: the embedded default, and the production path on Postgres, Redis and a
local S3-compatible server (moto's standalone server; a real HTTP S3 API, not patched mocks)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from tests.support import free_port, start_service, start_worker, stop, wait_for, wait_http_ready

POSTGRES_ADMIN_URL = "postgresql+psycopg2://postgres@127.0.0.1:5432/postgres"
REDIS_URL = "redis://127.0.0.1:6379"
REDIS_DB = 11  # a database index of its own, flushed by the test


@dataclass
class Service:
    url: str
    key: str
    env: dict[str, str]
    home: Path
    processes: list[subprocess.Popen] = field(default_factory=list)


def _base_env(home: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env["FLEETCAST_HOME_DIR"] = str(home)
    return env


def _embedded(tmp: Path) -> Iterator[Service]:
    home = tmp / "home"
    env = _base_env(home)
    port = free_port()
    log = tmp / "service.log"
    proc = start_service(env, port, log)
    try:
        url = f"http://127.0.0.1:{port}"
        wait_http_ready(url, proc, log)
        key = wait_for(lambda: (home / "admin-key.txt").exists() and (home / "admin-key.txt").read_text().strip(),
                       30, "admin key file")
        yield Service(url, key, env, home, [proc])
    finally:
        stop(proc)


def _production(tmp: Path) -> Iterator[Service]:
    import redis
    import sqlalchemy as sa

    try:
        admin = sa.create_engine(POSTGRES_ADMIN_URL, isolation_level="AUTOCOMMIT")
        with admin.connect() as c:
            c.execute(sa.text("SELECT 1"))
        redis.Redis.from_url(f"{REDIS_URL}/{REDIS_DB}").ping()
    except Exception as e:  # the production path needs the services; say which one is missing
        pytest.skip(f"production path needs Postgres at 127.0.0.1:5432 and Redis at 127.0.0.1:6379: {e}")
    db = f"fleetcast_e2e_{uuid.uuid4().hex[:10]}"
    with admin.connect() as c:
        c.execute(sa.text(f'CREATE DATABASE "{db}"'))
    redis.Redis.from_url(f"{REDIS_URL}/{REDIS_DB}").flushdb()
    s3_port = free_port()
    moto = subprocess.Popen([shutil.which("moto_server", path=str(Path(sys.executable).parent)) or "moto_server",
                             "-H", "127.0.0.1", "-p", str(s3_port)], stdout=open(tmp / "moto.log", "wb"),
                            stderr=subprocess.STDOUT, start_new_session=True)
    home = tmp / "home"
    env = _base_env(home)
    env.update({
        "FLEETCAST_DATABASE_URL": f"postgresql+psycopg2://postgres@127.0.0.1:5432/{db}",
        "FLEETCAST_BROKER_URL": f"{REDIS_URL}/{REDIS_DB}",
        "FLEETCAST_RESULT_BACKEND": f"{REDIS_URL}/{REDIS_DB}",
        "FLEETCAST_STORAGE_BACKEND": "s3",
        "FLEETCAST_S3_ENDPOINT_URL": f"http://127.0.0.1:{s3_port}",
        "FLEETCAST_S3_BUCKET": "fleetcast-e2e",
        "FLEETCAST_S3_ACCESS_KEY_ID": "testing",
        "FLEETCAST_S3_SECRET_ACCESS_KEY": "testing",
        "FLEETCAST_TRAIN_QUEUE": "gpu",  # exercise queue routing: train goes to the gpu worker
        "FLEETCAST_DIRECT_PART_BYTES": str(5 * 1024 * 1024),  # S3's smallest part: test files of a few MiB
    })
    procs: list[subprocess.Popen] = [moto]
    try:
        wait_for(lambda: _http_ok(f"http://127.0.0.1:{s3_port}/"), 30, "moto S3 server")
        import boto3

        boto3.client("s3", endpoint_url=env["FLEETCAST_S3_ENDPOINT_URL"], region_name="us-east-1",
                     aws_access_key_id="testing", aws_secret_access_key="testing").create_bucket(
            Bucket="fleetcast-e2e")
        cli = [sys.executable, "-m", "api.cli.main"]
        subprocess.run([*cli, "migrate"], env=env, check=True, capture_output=True)
        token = subprocess.run([*cli, "keys", "create", "--role", "admin", "--areas", "*"], env=env, check=True,
                               capture_output=True, text=True).stdout.strip().splitlines()[-1]
        procs.append(start_worker(env, tmp / "worker-cpu.log", queues="cpu"))
        procs.append(start_worker(env, tmp / "worker-gpu.log", queues="gpu"))
        port = free_port()
        api = subprocess.Popen([*cli, "serve", "--port", str(port), "--no-worker", "--no-migrate"], env=env,
                               stdout=open(tmp / "api.log", "wb"), stderr=subprocess.STDOUT, start_new_session=True)
        procs.append(api)
        url = f"http://127.0.0.1:{port}"
        wait_http_ready(url, api, tmp / "api.log")
        yield Service(url, token, env, home, procs)
    finally:
        for p in reversed(procs):
            stop(p)
        admin.dispose()
        with sa.create_engine(POSTGRES_ADMIN_URL, isolation_level="AUTOCOMMIT").connect() as c:
            c.execute(sa.text(f'DROP DATABASE IF EXISTS "{db}" WITH (FORCE)'))


@contextmanager
def throwaway_database(prefix: str) -> Iterator[str]:
    """A fresh Postgres database, dropped afterwards; its URL. Skips the test where Postgres is not there."""
    import sqlalchemy as sa

    admin = sa.create_engine(POSTGRES_ADMIN_URL, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as c:
            c.execute(sa.text("SELECT 1"))
    except Exception as e:  # the production path needs the service; say so
        admin.dispose()
        pytest.skip(f"needs Postgres at 127.0.0.1:5432: {e}")
    db = f"{prefix}_{uuid.uuid4().hex[:10]}"
    with admin.connect() as c:
        c.execute(sa.text(f'CREATE DATABASE "{db}"'))
    try:
        yield f"postgresql+psycopg2://postgres@127.0.0.1:5432/{db}"
    finally:
        with admin.connect() as c:
            c.execute(sa.text(f'DROP DATABASE IF EXISTS "{db}" WITH (FORCE)'))
        admin.dispose()


def _http_ok(url: str) -> bool:
    try:
        return httpx.get(url, timeout=2).status_code < 500
    except httpx.HTTPError:
        return False


@pytest.fixture(params=["embedded", "production"])
def service(request, tmp_path) -> Iterator[Service]:
    factory = _embedded if request.param == "embedded" else _production
    yield from factory(tmp_path)
