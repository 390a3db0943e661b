"""A Fleetcast service for the load benchmark (bench/load.py), started from nothing and torn down after.

- `embedded`: `fleetcast serve` in a fresh home directory: SQLite, Celery over SQLite, a local storage
  directory, and the embedded worker as a child of the API process.
- `production`: Postgres at 127.0.0.1:5432 (a throwaway database, dropped after), Redis at
  127.0.0.1:6379 (a database index of its own, flushed before and after) as broker and result backend,
  one Celery worker process, and the API as `fleetcast serve --no-worker`. Blobs go to a local storage
  directory: an S3 stand-in here (moto) would measure moto, not Fleetcast.

Also: the process tree of a service, for resident memory and CPU time read from /proc.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx

from api.cli.demo import free_port

ROOT = Path(__file__).resolve().parents[1]
POSTGRES_ADMIN_URL = "postgresql+psycopg2://postgres@127.0.0.1:5432/postgres"
REDIS_URL = "redis://127.0.0.1:6379"
REDIS_DB = 13  # not the e2e tests' index (11): both may run on one machine
CLI = [sys.executable, "-m", "api.cli.main"]
PAGE_BYTES = os.sysconf("SC_PAGE_SIZE")
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


@dataclass
class Service:
    backend: str
    description: str
    url: str
    key: str
    home: Path
    storage_dir: Path  # blobs are local on both backends
    api_pid: int
    worker_pids: list[int]  # roots of the worker process trees (the embedded worker is under api_pid)
    api_children_serve: bool = False  # the API's children are more API processes (--api-processes)

    def api_pids(self) -> list[int]:
        return [self.api_pid, *(descendants(self.api_pid) if self.api_children_serve else [])]


def _env(home: Path, settings: dict[str, str] | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FLEETCAST_")}
    env.update(settings or {})
    env["FLEETCAST_HOME_DIR"] = str(home)
    env["FLEETCAST_LOG_FORMAT"] = "text"
    return env


def _spawn(cmd: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    # A session of its own, so that stopping it stops its children (the embedded worker) too.
    return subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=open(log, "wb"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def _stop(proc: subprocess.Popen, timeout_s: float = 30.0) -> None:
    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _wait_ready(url: str, proc: subprocess.Popen, log: Path, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the API exited ({proc.returncode}):\n{log.read_text()[-4000:]}")
        try:
            if httpx.get(f"{url}/readyz", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    raise RuntimeError(f"the API did not become ready in {timeout_s} s:\n{log.read_text()[-4000:]}")


@contextmanager
def embedded(tmp: Path, settings: dict[str, str] | None = None) -> Iterator[Service]:
    home = tmp / "home"
    port = free_port()
    log = tmp / "serve.log"
    proc = _spawn([*CLI, "serve", "--port", str(port)], _env(home, settings), log)
    try:
        url = f"http://127.0.0.1:{port}"
        _wait_ready(url, proc, log)
        key_file = home / "admin-key.txt"
        deadline = time.monotonic() + 30
        while not (key_file.exists() and key_file.read_text().strip()):
            if time.monotonic() > deadline:
                raise RuntimeError("no admin key file after 30 s")
            time.sleep(0.2)
        yield Service("embedded", "SQLite, Celery over SQLite, local storage directory, embedded worker "
                      "(1 process)", url, key_file.read_text().strip(), home, home / "storage", proc.pid, [])
    finally:
        _stop(proc)


@contextmanager
def production(tmp: Path, api_processes: int = 1, settings: dict[str, str] | None = None) -> Iterator[Service]:
    import redis
    import sqlalchemy as sa

    admin = sa.create_engine(POSTGRES_ADMIN_URL, isolation_level="AUTOCOMMIT")
    broker = redis.Redis.from_url(f"{REDIS_URL}/{REDIS_DB}")
    try:
        with admin.connect() as c:
            c.execute(sa.text("SELECT 1"))
        broker.ping()
    except Exception as e:  # which of the two is missing, in one line
        raise SystemExit(f"--backend production needs Postgres at 127.0.0.1:5432 and Redis at "
                         f"127.0.0.1:6379: {e}") from e
    db = f"fleetcast_load_{uuid.uuid4().hex[:10]}"
    with admin.connect() as c:
        c.execute(sa.text(f'CREATE DATABASE "{db}"'))
    broker.flushdb()
    home = tmp / "home"
    env = _env(home, settings)
    env.update({
        "FLEETCAST_DATABASE_URL": f"postgresql+psycopg2://postgres@127.0.0.1:5432/{db}",
        "FLEETCAST_BROKER_URL": f"{REDIS_URL}/{REDIS_DB}",
        "FLEETCAST_RESULT_BACKEND": f"{REDIS_URL}/{REDIS_DB}",
    })
    env.setdefault("FLEETCAST_STORAGE_BACKEND", "local")  # bench/ingest.py points it at an S3 server
    procs: list[subprocess.Popen] = []
    try:
        subprocess.run([*CLI, "migrate"], env=env, cwd=ROOT, check=True, capture_output=True)
        token = subprocess.run([*CLI, "keys", "create", "--role", "admin", "--areas", "*"], env=env, cwd=ROOT,
                               check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1]
        worker = _spawn([sys.executable, "-m", "celery", "-A", "workers.celery_app:celery_app", "worker",
                         "-Q", "cpu,gpu", "--concurrency", "1", "--loglevel", "warning", "--without-gossip",
                         "--without-mingle"], env, tmp / "worker.log")
        procs.append(worker)
        port = free_port()
        api = _spawn([*CLI, "serve", "--port", str(port), "--no-worker", "--no-migrate", "--api-processes",
                      str(api_processes)], env, tmp / "serve.log")
        procs.append(api)
        url = f"http://127.0.0.1:{port}"
        _wait_ready(url, api, tmp / "serve.log")
        yield Service("production", f"Postgres (throwaway database), Redis broker and result backend, local "
                      f"storage directory, 1 Celery worker process (concurrency 1), {api_processes} API "
                      "process(es)", url, token, home, home / "storage", api.pid, [worker.pid],
                      api_children_serve=api_processes > 1)
    finally:
        for p in reversed(procs):
            _stop(p)
        admin.dispose()
        with sa.create_engine(POSTGRES_ADMIN_URL, isolation_level="AUTOCOMMIT").connect() as c:
            c.execute(sa.text(f'DROP DATABASE IF EXISTS "{db}" WITH (FORCE)'))
        broker.flushdb()
        broker.close()


def start(backend: str, tmp: Path, api_processes: int = 1,  # noqa: ANN201 - a context manager of Service
          settings: dict[str, str] | None = None):
    """`settings`: FLEETCAST_* variables for the service (the bench's own environment's are dropped)."""
    return embedded(tmp, settings) if backend == "embedded" else production(tmp, api_processes, settings)


# Process trees, from /proc.

def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            stat = Path(entry.path, "stat").read_text()
        except OSError:
            continue  # it exited meanwhile
        # The command name may hold spaces and parentheses; the fields after its last ")" do not.
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        tree.setdefault(ppid, []).append(int(entry.name))
    return tree


def descendants(pid: int) -> list[int]:
    tree, out, todo = _children(), [], [pid]
    while todo:
        p = todo.pop()
        out.extend(tree.get(p, []))
        todo.extend(tree.get(p, []))
    return out


def rss_bytes(pid: int) -> int:
    """Resident set of one process (0 once it has exited)."""
    try:
        return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * PAGE_BYTES
    except (OSError, IndexError):
        return 0


def peak_rss_bytes(pid: int) -> int:
    """The kernel's high-water mark of the process's resident set (VmHWM): a peak between samples too."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def cpu_seconds(pid: int) -> tuple[float, float]:
    """(user, system) CPU time of one process so far; zeros once it has exited."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0, 0.0
    return int(fields[11]) / CLOCK_TICKS, int(fields[12]) / CLOCK_TICKS  # utime, stime
