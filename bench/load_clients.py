"""The load benchmark's clients (bench/load.py): seeded upload bodies, the uploading process with its
threads, the status pollers, and a probe of the pollers' own event-loop lag."""

from __future__ import annotations

import asyncio
import hashlib
import random
import resource
import threading
import time
from collections.abc import Iterator

import aiohttp
import httpx
import numpy as np

MB = 10**6
CHUNK_BYTES = 1024 * 1024  # what the client hands the socket at a time


# Bodies: deterministic, made and hashed chunk by chunk.

def body_chunks(seed: int, size: int, chunk_bytes: int = CHUNK_BYTES) -> Iterator[bytes]:
    rng = np.random.default_rng(seed)
    left = size
    while left > 0:
        n = min(chunk_bytes, left)
        yield rng.bytes(n)
        left -= n


def _upload_one(client: httpx.Client, area: str, seed: int, size: int, rate_bytes_s: float = 0.0) -> dict:
    digest = hashlib.sha256()

    def stream() -> Iterator[bytes]:
        sent, t0 = 0, time.monotonic()
        for chunk in body_chunks(seed, size):
            if rate_bytes_s:  # paced: never ahead of the rate
                time.sleep(max(0.0, t0 + sent / rate_bytes_s - time.monotonic()))
            digest.update(chunk)
            sent += len(chunk)
            yield chunk

    record = {"seed": seed, "bytes": size, "started": time.monotonic()}
    try:
        # Content-Length given, so httpx sends the body plainly instead of chunked.
        r = client.post(f"/v1/areas/{area}/logs", content=stream(), params={"filename": f"load-{seed}.bin"},
                        headers={"Content-Length": str(size), "Content-Type": "application/octet-stream"})
        record.update(status=r.status_code, body=r.json() if r.headers.get("content-type", "").startswith(
            "application/json") else r.text[:500])
    except httpx.HTTPError as e:  # a failed upload is a finding: recorded, and the checks fail
        record.update(status=None, body=f"{type(e).__name__}: {e}")
    record.update(ended=time.monotonic(), sha256=digest.hexdigest())
    return record


def uploader_process(url: str, key: str, area: str, uploaders: int, size: int, seconds: float, once: bool,
                     rate_mb_s: float, conn) -> None:  # noqa: ANN001 - a multiprocessing Connection
    """The uploading client, in a process of its own: `uploaders` threads, one connection each."""
    conn.send("ready")
    start_at = conn.recv()
    time.sleep(max(0.0, start_at - time.monotonic()))
    deadline = start_at + seconds
    records: list[dict] = []
    lock = threading.Lock()

    def run(index: int) -> None:
        with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"},
                          timeout=httpx.Timeout(600.0)) as client:
            k = 0
            while k == 0 or (not once and time.monotonic() < deadline):
                record = _upload_one(client, area, 1_000_000 * (index + 1) + k, size, rate_mb_s * MB / uploaders)
                record["uploader"] = index
                with lock:
                    records.append(record)
                k += 1

    threads = [threading.Thread(target=run, args=(i,)) for i in range(uploaders)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    usage = resource.getrusage(resource.RUSAGE_SELF)
    conn.send({"records": records, "cpu_s": usage.ru_utime + usage.ru_stime, "max_rss_bytes": usage.ru_maxrss * 1024})


# Pollers: one event loop, one connection per poller. aiohttp, not httpx: on a machine shared with the
# service, the measuring client's own CPU per request is latency it adds to what it measures; httpx
# cost about 2.5 ms a request here, and with aiohttp the pollers' loop lag p99 fell from 25-60 to 5-9 ms.

async def _poller(session: aiohttp.ClientSession, path: str, start_at: float, deadline: float, interval_s: float,
                  offset_s: float, latencies: list[float], failures: list[str]) -> None:
    await asyncio.sleep(max(0.0, start_at + offset_s - time.monotonic()))
    while time.monotonic() < deadline:
        t0 = time.perf_counter()
        try:
            async with session.get(path) as r:
                body = await r.read()
        except (TimeoutError, aiohttp.ClientError) as e:
            failures.append(f"{type(e).__name__}: {e}")
            continue
        latencies.append(time.perf_counter() - t0)
        if r.status != 200:
            failures.append(f"HTTP {r.status}: {body[:200].decode(errors='replace')}")
        if interval_s:
            await asyncio.sleep(interval_s)


async def _loop_lag(start_at: float, deadline: float, lags: list[float]) -> None:
    """How late the pollers' own event loop wakes up: client-side delay inside the measured latencies."""
    await asyncio.sleep(max(0.0, start_at - time.monotonic()))
    while time.monotonic() < deadline:
        t = time.perf_counter()
        await asyncio.sleep(0.01)
        lags.append(time.perf_counter() - t - 0.01)


async def poll_phase(url: str, key: str, job_id: str, pollers: int, start_at: float, seconds: float,
                     interval_s: float) -> dict:
    latencies: list[float] = []
    failures: list[str] = []
    lags: list[float] = []
    deadline = start_at + seconds
    rng = random.Random(0)  # staggered starts, so the pollers do not fire in lockstep
    connector = aiohttp.TCPConnector(limit=pollers, limit_per_host=pollers)
    async with aiohttp.ClientSession(base_url=url, headers={"Authorization": f"Bearer {key}"}, connector=connector,
                                     timeout=aiohttp.ClientTimeout(total=60.0)) as session:
        await asyncio.gather(
            _loop_lag(start_at, deadline, lags),
            *(_poller(session, f"/v1/jobs/{job_id}", start_at, deadline, interval_s,
                      rng.uniform(0.0, interval_s), latencies, failures) for _ in range(pollers)))
    return {"latencies_s": latencies, "failures": failures, "loop_lag_s": lags}
