"""The heartbeat of a running stage: a thread that touches the stage's row while its body works, so
the reaper can tell a slow stage (it beats) from one whose worker is gone (it does not)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from storage import repositories as repo
from storage.db import session_scope

log = logging.getLogger("fleetcast.workers")


@contextmanager
def heartbeat(job_id: str, stage: str, interval_s: float) -> Iterator[None]:
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(interval_s):
            try:
                with session_scope() as s:
                    repo.touch_stage(s, job_id, stage)
            except Exception as e:  # the database is down: keep trying; the reaper judges the silence
                log.warning("heartbeat of stage %s not written: %s: %s", stage, type(e).__name__, e)

    thread = threading.Thread(target=beat, name=f"heartbeat-{stage}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=interval_s + 5)
