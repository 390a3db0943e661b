"""The ingest budget of one API process: every upload body it reads, together, at most
`FLEETCAST_INGEST_MB_PER_S` (MB = 10^6 bytes; 0 turns it off). `fleetcast serve --api-processes N`
gives each of its processes 1/N of the setting, so the setting is the host's.

Unbounded, a handful of uploads over a fast link take all the CPU a process can get (receiving,
hashing and writing bodies), and every status poll then waits for a core: measured on 2 cores, 190-280 MB/s
of uploads put poll p99 at 0.4-0.8 s (docs/benchmarks.md). Capped, an upload only reads its socket more slowly; TCP flow
control slows the sender, nothing is buffered, and the process keeps CPU for other requests.

A token bucket shared by the process's uploads: each chunk takes its size in tokens and, once the
bucket is empty, waits until the rate has paid for it. Waiting in turn, uploads share the budget.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable

MB = 10**6
BURST_S = 0.25  # a full bucket holds this many seconds of budget: short uploads are not slowed


class IngestLimiter:
    def __init__(self, mb_per_s: float, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], Awaitable[None]] = asyncio.sleep) -> None:
        if mb_per_s < 0:
            raise ValueError(f"ingest limit must be 0 (off) or positive, not {mb_per_s} MB/s")
        self.bytes_per_s = mb_per_s * MB
        self.capacity = self.bytes_per_s * BURST_S
        self._clock, self._sleep = clock, sleep
        self._tokens = self.capacity
        self._updated = clock()

    @property
    def enabled(self) -> bool:
        return self.bytes_per_s > 0

    def reserve(self, n: int) -> float:
        """Takes `n` bytes of budget now; returns how many seconds the caller must wait before reading
        them. Later callers queue behind the debt of earlier ones."""
        if not self.enabled:
            return 0.0
        now = self._clock()
        self._tokens = min(self.capacity, self._tokens + (now - self._updated) * self.bytes_per_s)
        self._updated = now
        self._tokens -= n
        return max(0.0, -self._tokens / self.bytes_per_s)

    async def take(self, n: int) -> None:
        wait = self.reserve(n)
        if wait > 0:
            await self._sleep(wait)


_limiters: dict[float, IngestLimiter] = {}


def ingest_limiter(mb_per_s: float) -> IngestLimiter:
    """This process's limiter for the configured rate (one per rate, so a changed setting takes effect)."""
    limiter = _limiters.get(mb_per_s)
    if limiter is None:
        limiter = _limiters[mb_per_s] = IngestLimiter(mb_per_s)
    return limiter
