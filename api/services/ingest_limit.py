"""The ingest budget of one API host: every upload body its API processes read, together, at most
`FLEETCAST_INGEST_MB_PER_S` (MB = 10^6 bytes; 0 turns it off).

Where Redis is configured (FLEETCAST_LIMITS_REDIS_URL, else the broker's when the broker is Redis), the
host's processes take from one bucket kept there, under `FLEETCAST_INGEST_BUDGET_SCOPE` (the host name by
default), so one busy process may use the whole budget and N processes never take N times it. Hosts that
name the same scope share one budget: a cap on what the whole service ingests. Without Redis (the embedded
default) each of `FLEETCAST_API_PROCESSES` processes (`fleetcast serve --api-processes N` sets it) keeps
an even share in memory; so does a process whose Redis cannot be reached, until it can again.

Unbounded, a handful of uploads over a fast link take all the CPU a process can get (receiving,
hashing and writing bodies), and every status poll then waits for a core: measured on 2 cores, 190-280 MB/s
of uploads put poll p99 at 0.4-0.8 s (docs/benchmarks.md). Capped, an upload only reads its socket more slowly; TCP flow
control slows the sender, nothing is buffered, and the process keeps CPU for other requests.

A token bucket shared by the process's uploads: each chunk takes its size in tokens and, once the
bucket is empty, waits until the rate has paid for it. Waiting in turn, uploads share the budget.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import time
from collections.abc import Awaitable, Callable

from storage.settings import Settings, limits_redis_url

log = logging.getLogger("fleetcast.api.ingest")
MB = 10**6
BURST_S = 0.25  # a full bucket holds this many seconds of budget: short uploads are not slowed
RETRY_REDIS_S = 5.0  # after a Redis failure, the process's own share is used this long before Redis again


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


# The same bucket in Redis, atomically: the key holds the time (Redis's clock, shared by every host) at
# which the bucket is full again; taking n bytes moves it n / rate later. The wait is whatever lies beyond
# one burst. Numbers go back as strings: Redis truncates a Lua number to an integer.
_TAKE = """
local t = redis.call('TIME')
local now = tonumber(t[1]) + tonumber(t[2]) / 1000000
local full = tonumber(redis.call('GET', KEYS[1]) or '0')
if full < now then full = now end
full = full + tonumber(ARGV[1])
redis.call('SET', KEYS[1], string.format('%.6f', full), 'PX', math.floor((full - now) * 1000) + 1000)
return string.format('%.6f', full - now)
"""


class RedisIngestLimiter:
    """One budget for every process (and host) that names the same scope. If Redis cannot be reached the
    process falls back to its even share in memory, so an outage neither stops uploads nor lifts the cap."""

    PREFIX = "fleetcast:ingest-budget:"
    enabled = True

    def __init__(self, url: str, mb_per_s: float, scope: str, fallback: IngestLimiter,
                 sleep: Callable[[float], Awaitable[None]] = asyncio.sleep) -> None:
        import redis

        if mb_per_s <= 0:
            raise ValueError(f"a shared ingest budget must be positive, not {mb_per_s} MB/s")
        self.bytes_per_s = mb_per_s * MB
        self.key = self.PREFIX + scope
        self.fallback = fallback
        self._sleep = sleep
        client = redis.Redis.from_url(url, socket_timeout=0.5, socket_connect_timeout=0.5,
                                      client_name=f"fleetcast-ingest:{socket.gethostname()}:{os.getpid()}")
        self._take = client.register_script(_TAKE)
        self._redis_down_until = 0.0

    def reserve(self, n: int) -> float:
        if time.monotonic() < self._redis_down_until:
            return self.fallback.reserve(n)
        try:
            debt_s = float(self._take(keys=[self.key], args=[f"{n / self.bytes_per_s:.9f}"]))
        except Exception as e:  # noqa: BLE001 - any Redis failure: this process's share meanwhile
            log.warning("ingest budget falls back to this process's share for %.0f s: Redis: %s", RETRY_REDIS_S, e)
            self._redis_down_until = time.monotonic() + RETRY_REDIS_S
            return self.fallback.reserve(n)
        return max(0.0, debt_s - BURST_S)

    async def take(self, n: int) -> None:
        # In a thread: a Redis round trip (or its timeout) never stalls the event loop's other requests.
        wait = await asyncio.to_thread(self.reserve, n)
        if wait > 0:
            await self._sleep(wait)


Limiter = IngestLimiter | RedisIngestLimiter
_limiters: dict[tuple, Limiter] = {}


def ingest_limiter(settings: Settings) -> Limiter:
    """This process's limiter for the configured budget (one per configuration, so a changed setting takes
    effect): shared through Redis where Redis is configured, else this process's even share."""
    url = limits_redis_url(settings) if settings.ingest_mb_per_s > 0 else ""
    scope = settings.ingest_budget_scope or socket.gethostname()
    cache_key = (settings.ingest_mb_per_s, settings.api_processes, url, scope)
    limiter = _limiters.get(cache_key)
    if limiter is None:
        share = IngestLimiter(settings.ingest_mb_per_s / settings.api_processes)
        limiter = RedisIngestLimiter(url, settings.ingest_mb_per_s, scope, share) if url else share
        _limiters[cache_key] = limiter
    return limiter
