"""The ingest budget (api/services/ingest_limit.py) on a simulated clock, and an upload through it: the
limit slows reading, never changes what is stored. Shared through Redis: tests/e2e/test_shared_ingest_budget.py."""

from __future__ import annotations

import asyncio
import hashlib

import pytest

from api.services.ingest_limit import BURST_S, MB, IngestLimiter, ingest_limiter
from api.services.uploads import spool_upload


class Clock:
    """Simulated time: sleeping advances it, so nothing here waits for real."""

    def __init__(self) -> None:
        self.now = 0.0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.now

    async def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds


def test_a_full_bucket_lets_a_burst_through_then_the_rate_paces() -> None:
    clock = Clock()
    limiter = IngestLimiter(10.0, clock=clock, sleep=clock.sleep)
    burst = int(10 * MB * BURST_S)
    assert limiter.reserve(burst) == 0.0  # the first quarter second of budget is there at once
    assert limiter.reserve(MB) == pytest.approx(0.1)  # then 1 MB costs 1/10 s at 10 MB/s


def test_concurrent_uploads_share_one_budget() -> None:
    clock = Clock()
    limiter = IngestLimiter(10.0, clock=clock, sleep=clock.sleep)
    limiter.reserve(int(10 * MB * BURST_S))  # empty the bucket
    waits = [limiter.reserve(MB) for _ in range(5)]  # five uploads, 1 MB each, at the same instant
    assert waits == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5])  # queued behind each other: 10 MB/s in all


def test_budget_refills_with_time_up_to_the_burst() -> None:
    clock = Clock()
    limiter = IngestLimiter(10.0, clock=clock, sleep=clock.sleep)
    limiter.reserve(int(10 * MB * BURST_S))
    clock.now += 60.0  # an idle minute refills no more than one burst
    assert limiter.reserve(int(10 * MB * BURST_S)) == 0.0
    assert limiter.reserve(MB) == pytest.approx(0.1)


def test_zero_turns_the_limit_off_and_negative_is_refused() -> None:
    clock = Clock()
    off = IngestLimiter(0.0, clock=clock, sleep=clock.sleep)
    assert not off.enabled
    assert all(off.reserve(1000 * MB) == 0.0 for _ in range(3))
    with pytest.raises(ValueError, match="must be 0 .off. or positive"):
        IngestLimiter(-1.0)


def test_without_redis_each_of_the_hosts_processes_keeps_an_even_share() -> None:
    from api.cli.server import ingest_share_env
    from storage.settings import Settings

    env = ingest_share_env(2)
    assert env == {"FLEETCAST_API_PROCESSES": "2"}
    s = Settings(_env_file=None, broker_url="sqla+sqlite:////tmp/b.db", ingest_mb_per_s=125.0,
                 api_processes=int(env["FLEETCAST_API_PROCESSES"]))
    limiter = ingest_limiter(s)
    assert isinstance(limiter, IngestLimiter) and limiter.bytes_per_s == 62.5 * MB


def test_one_limiter_per_configuration_in_a_process() -> None:
    from storage.settings import Settings

    s = Settings(_env_file=None, broker_url="sqla+sqlite:////tmp/b.db")
    assert ingest_limiter(s) is ingest_limiter(s.model_copy())
    assert ingest_limiter(s) is not ingest_limiter(s.model_copy(update={"ingest_mb_per_s": 50.0}))


def test_a_limited_upload_is_paced_and_stored_whole(tmp_path) -> None:  # noqa: ANN001
    clock = Clock()
    limiter = IngestLimiter(1.0, clock=clock, sleep=clock.sleep)  # 1 MB/s: a 0.25 MB burst
    chunks = [bytes([i]) * 256_000 for i in range(8)]  # 2.048 MB

    async def body():  # noqa: ANN202
        for c in chunks:
            yield c

    path, sha, size = asyncio.run(spool_upload(body(), tmp_path, 10 * MB, limiter))
    assert size == 2_048_000
    assert sha == hashlib.sha256(b"".join(chunks)).hexdigest()
    assert path.read_bytes() == b"".join(chunks)
    # 2.048 MB at 1 MB/s after a 0.25 MB burst: the reads were spread over 1.798 s of (simulated) time.
    assert sum(clock.slept) == pytest.approx(1.798)
