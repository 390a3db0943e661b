"""Failed authentication, limited per client address: after `auth_failures_per_minute` invalid keys
from one address within a minute, every request from it that carries a key is answered 429 (with
Retry-After) until the oldest failure leaves the window. Counted per API process, in memory: with
several replicas an address gets that many per replica. Behind a reverse proxy, run uvicorn with
--proxy-headers (and --forwarded-allow-ips) so the client address is the caller's, not the proxy's.

Vehicles behind one carrier NAT share an address: one vehicle with a wrong key can lock the others out
for a minute. The limit is a setting for that reason (FLEETCAST_AUTH_FAILURES_PER_MINUTE, 0 turns it off).
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque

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


LIMITER = FailedAuthLimiter()
