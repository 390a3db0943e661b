"""Bench only: `bench/soak.py --tracemalloc` puts this folder on PYTHONPATH of the service it starts. In the
API process (`fleetcast serve`) it traces allocations from the start, and each SIGUSR2 dumps a snapshot
to $BENCH_TRACEMALLOC_DIR/<pid>-<n>.snap for the soak to compare. Other processes (the worker) are left
alone. Tracing slows every allocation, so a traced soak names what memory holds; its timings are not the
service's."""

import os
import signal
import sys
import tracemalloc

_DIR = os.environ.get("BENCH_TRACEMALLOC_DIR")

if _DIR and "serve" in sys.argv:
    tracemalloc.start(10)
    _dumps = [0]

    def _dump(_signum: int, _frame: object) -> None:
        _dumps[0] += 1
        tracemalloc.take_snapshot().dump(os.path.join(_DIR, f"{os.getpid()}-{_dumps[0]}.snap"))

    signal.signal(signal.SIGUSR2, _dump)
