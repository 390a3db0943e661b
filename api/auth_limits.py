"""Failed authentication, limited per client address: after `auth_failures_per_minute` invalid keys
from one address within a minute, every request from it that carries a key is answered 429 (with
Retry-After) until the oldest failure leaves the window. Where Redis is configured (the broker's, or
FLEETCAST_LIMITS_REDIS_URL) the failures are counted there, once for every API process and host; in the
embedded default they are counted per process, in memory. Behind a reverse proxy, run uvicorn with
--proxy-headers (and --forwarded-allow-ips) so the client address is the caller's, not the proxy's.

Vehicles behind one carrier NAT share an address: one vehicle with a wrong key can lock the others out
for a minute. The limit is a setting for that reason (FLEETCAST_AUTH_FAILURES_PER_MINUTE, 0 turns it off).
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from collections import OrderedDict, deque

from storage.settings import Settings, limits_redis_url

log = logging.getLogger("fleetcast.api.auth")

WINDOW_S = 60.0
MAX_ADDRESSES = 100_000  # the least recently failing addresses are forgotten first


class FailedAuthLimiter:
    def __init__(self) -> None:
        self._failures: OrderedDict[str, deque[float]] = OrderedDict()
        self._lock = threading.Lock()

    def retry_after(self, address: str, limit: int, now: float | None = None) -> int | None:
        """Seconds until `address` may try again, or None when it is under the limit."""
        if limit <= 0:
            return None
        now = time.monotonic() if now is None else now
        with self._lock:
            times = self._failures.get(address)
            if not times:
                return None
            while times and times[0] <= now - WINDOW_S:
                times.popleft()
            if len(times) < limit:
                return None
            return max(1, int(times[0] + WINDOW_S - now + 0.999))

    def failed(self, address: str, now: float | None = None) -> None:
        now = time.monotonic() if now is None else now
        with self._lock:
            times = self._failures.pop(address, None) or deque()
            times.append(now)
            self._failures[address] = times
            while len(self._failures) > MAX_ADDRESSES:
                self._failures.popitem(last=False)


class RedisFailedAuthLimiter:
    """The same sliding window in Redis: one sorted set of failure times per address, shared by every API
    process and host. If Redis cannot be reached the process falls back to its own count, so a Redis
    outage never locks every caller out, nor lets one caller try without limit."""

    PREFIX = "fleetcast:auth-failures:"

    def __init__(self, url: str) -> None:
        import redis

        self.redis = redis.Redis.from_url(url, socket_timeout=0.5, socket_connect_timeout=0.5)
        self.fallback = FailedAuthLimiter()

    def retry_after(self, address: str, limit: int, now: float | None = None) -> int | None:
        if limit <= 0:
            return None
        now = time.time() if now is None else now
        key = self.PREFIX + address
        try:
            pipe = self.redis.pipeline()
            pipe.zremrangebyscore(key, "-inf", now - WINDOW_S)
            pipe.zcard(key)
            pipe.zrange(key, 0, 0, withscores=True)
            _, count, oldest = pipe.execute()
        except Exception as e:  # noqa: BLE001 - any Redis failure: count in this process meanwhile
            log.warning("failed-login counts fall back to this process: Redis: %s", e)
            return self.fallback.retry_after(address, limit)
        if count < limit or not oldest:
            return None
        return max(1, int(oldest[0][1] + WINDOW_S - now + 0.999))

    def failed(self, address: str, now: float | None = None) -> None:
        now = time.time() if now is None else now
        key = self.PREFIX + address
        try:
            pipe = self.redis.pipeline()
            pipe.zadd(key, {uuid.uuid4().hex: now})
            pipe.expire(key, int(WINDOW_S) + 1)
            pipe.execute()
        except Exception as e:  # noqa: BLE001 - as above
            log.warning("failed-login counts fall back to this process: Redis: %s", e)
            self.fallback.failed(address)


_limiters: dict[str, FailedAuthLimiter | RedisFailedAuthLimiter] = {}


def auth_limiter(settings: Settings) -> FailedAuthLimiter | RedisFailedAuthLimiter:
    """The process's limiter: Redis-backed where Redis is configured, else in memory."""
    url = limits_redis_url(settings)
    limiter = _limiters.get(url)
    if limiter is None:
        limiter = _limiters[url] = RedisFailedAuthLimiter(url) if url else FailedAuthLimiter()
    return limiter
