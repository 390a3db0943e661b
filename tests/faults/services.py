"""Private Redis and Postgres servers that a fault test may kill and restart without touching the
machine's shared ones. Each runs from the system binaries on a free port in the test's directory."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest

from tests.support import free_port, wait_for

PG_BIN = Path(os.environ.get("FLEETCAST_PG_BIN", "/usr/lib/postgresql/15/bin"))


class PrivateRedis:
    """redis-server without persistence, the worst case (the compose file keeps an append-only file): a
    restart loses every queued message."""

    def __init__(self, directory: Path) -> None:
        binary = shutil.which("redis-server")
        if binary is None:
            pytest.skip("redis-server is not installed")
        self.binary, self.dir, self.port = binary, directory, free_port()
        directory.mkdir(parents=True, exist_ok=True)
        self.proc: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> PrivateRedis:
        self.proc = subprocess.Popen([self.binary, "--port", str(self.port), "--bind", "127.0.0.1", "--save", "",
                                      "--appendonly", "no", "--dir", str(self.dir)],
                                     stdout=open(self.dir / "redis.log", "ab"), stderr=subprocess.STDOUT)
        import redis

        wait_for(lambda: _redis_up(redis.Redis(port=self.port)), 20, "private redis")
        return self

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def _redis_up(client) -> bool:  # noqa: ANN001
    try:
        return bool(client.ping())
    except Exception:
        return False


class PrivatePostgres:
    """A throwaway cluster owned by the `postgres` user (initdb refuses root)."""

    def __init__(self) -> None:
        if not (PG_BIN / "initdb").exists():
            pytest.skip(f"Postgres server binaries not found in {PG_BIN} (set FLEETCAST_PG_BIN)")
        # Not under pytest's tmp_path: its parents are private to root, and the server runs as postgres.
        self.dir, self.port = Path(tempfile.mkdtemp(prefix="fleetcast-pg-")), free_port()
        if os.geteuid() == 0:
            shutil.chown(self.dir, "postgres")
        self._as_owner(f"{PG_BIN}/initdb -D {self.dir}/data -A trust -U postgres")

    @property
    def url(self) -> str:
        return f"postgresql+psycopg2://postgres@127.0.0.1:{self.port}/postgres"

    def _as_owner(self, command: str) -> None:
        argv = ["su", "postgres", "-s", "/bin/sh", "-c", command] if os.geteuid() == 0 else ["sh", "-c", command]
        done = subprocess.run(argv, capture_output=True, text=True)
        if done.returncode != 0:
            raise AssertionError(f"{command} failed: {done.stdout}{done.stderr}")

    def start(self) -> PrivatePostgres:
        self._as_owner(f"{PG_BIN}/pg_ctl -D {self.dir}/data -l {self.dir}/postgres.log -w "
                       f"-o '-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1' start")
        return self

    def stop(self, mode: str = "immediate") -> None:
        """`immediate` is a crash as clients see it: every connection drops at once."""
        self._as_owner(f"{PG_BIN}/pg_ctl -D {self.dir}/data -m {mode} -w stop")

    def remove(self) -> None:
        subprocess.run(["sh", "-c", f"{PG_BIN}/pg_ctl -D {self.dir}/data status >/dev/null && "
                        f"su postgres -s /bin/sh -c '{PG_BIN}/pg_ctl -D {self.dir}/data -m immediate -w stop'"],
                       capture_output=True)
        shutil.rmtree(self.dir, ignore_errors=True)
