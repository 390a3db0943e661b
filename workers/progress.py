"""Stage progress written to the database as work goes, throttled; it doubles as the heartbeat and
the point where a running stage notices that its job was cancelled."""

from __future__ import annotations

import time
from typing import Any

from core.errors import FleetcastError
from storage import repositories as repo
from storage.db import session_scope


class JobCancelled(FleetcastError):
    kind = "job_cancelled"


class StageProgress:
    def __init__(self, job_id: str, stage: str, min_interval_s: float = 0.5) -> None:
        self.job_id = job_id
        self.stage = stage
        self.min_interval_s = min_interval_s
        self.counters: dict[str, Any] = {}
        self._last = 0.0

    def __call__(self, fraction: float, counters: dict[str, Any] | None = None, force: bool = False) -> None:
        if counters:
            self.counters.update(counters)
        now = time.monotonic()
        if not force and now - self._last < self.min_interval_s:
            return
        self._last = now
        with session_scope() as s:
            if repo.job_state(s, self.job_id) == "cancelled":
                raise JobCancelled("job was cancelled", job=self.job_id, stage=self.stage)
            repo.set_stage_progress(s, self.job_id, self.stage, fraction, dict(self.counters))
