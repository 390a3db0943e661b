"""Bench only: `bench/soak.py --tracemalloc` or `--sqlite-cache-kib` puts this folder on PYTHONPATH of the
service it starts, and only its API process (`fleetcast serve`) is changed; the worker is left alone.
- $BENCH_TRACEMALLOC_DIR: allocations are traced from the start, and each SIGUSR2 dumps a snapshot to
  <dir>/<pid>-<n>.snap for the soak to compare. Tracing slows every allocation, so a traced soak names
  what memory holds; its timings are not the service's.
- $BENCH_SQLITE_CACHE_KIB: every SQLite connection's page cache is capped at that many KiB (SQLite's
  default is 2,000), to tell whether memory growth is held there."""

import os
import signal
import sys
import tracemalloc

_DIR = os.environ.get("BENCH_TRACEMALLOC_DIR")
_CACHE_KIB = os.environ.get("BENCH_SQLITE_CACHE_KIB")

if _CACHE_KIB and "serve" in sys.argv:
    from sqlalchemy import event
    from sqlalchemy.engine import Engine

    @event.listens_for(Engine, "connect")
    def _small_cache(dbapi_connection, _record) -> None:  # noqa: ANN001 - a DB-API connection
        if type(dbapi_connection).__module__.startswith("sqlite3"):
            dbapi_connection.execute(f"PRAGMA cache_size=-{int(_CACHE_KIB)}")

if _DIR and "serve" in sys.argv:
    tracemalloc.start(10)
    _dumps = [0]

    def _dump(_signum: int, _frame: object) -> None:
        _dumps[0] += 1
        tracemalloc.take_snapshot().dump(os.path.join(_DIR, f"{os.getpid()}-{_dumps[0]}.snap"))

    signal.signal(signal.SIGUSR2, _dump)
