"""The client side of resumable uploads (docs/api.md, "Resumable uploads"): tus through the API on any
backend, or parts straight to the bucket where the service stores on S3.

Resuming needs no state on the client: a session is created with the file's sha256 and size, and the
service answers a second creation for the same file with the unfinished session, so a new run (or
another machine) continues from the offset the service holds. Every request is retried with
exponential backoff and jitter (tenacity); a part interrupted midway is sent again whole."""

from __future__ import annotations

import base64
import hashlib
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import httpx
from tenacity import Retrying, retry_if_exception, stop_after_attempt, wait_random_exponential

from api.cli.client import ClientError, FleetcastClient

TUS = {"Tus-Resumable": "1.0.0"}
HASH_BYTES = 8 * 1024 * 1024
SEND_BYTES = 1024 * 1024


@dataclass
class UploadOutcome:
    log_id: str
    upload_id: str
    protocol: str
    resumed_from: int  # bytes the service already held when this run began
    parts_sent: int  # parts (PATCH bodies or S3 parts) this run sent, the re-sent ones included
    retries: int = 0
    sent_s: float = 0.0  # seconds until the service held every byte, before the worker's verification


def _transient(e: BaseException) -> bool:
    """Worth another try: the link, an overloaded or restarting service, or an offset that moved. Other
    conflicts (no S3 backend, an upload already closed) answer the same every time."""
    if isinstance(e, httpx.TransportError):
        return True
    if not isinstance(e, ClientError):
        return False
    status = e.where.get("status")
    return status in (423, 429, 500, 502, 503, 504) or (status == 409 and e.where.get("error") == "offset_mismatch")


def file_sha256(path: Path, on_progress: Callable[[int], None] | None = None) -> str:
    digest, done = hashlib.sha256(), 0
    with open(path, "rb") as fh:
        while block := fh.read(HASH_BYTES):
            digest.update(block)
            done += len(block)
            if on_progress:
                on_progress(done)
    return digest.hexdigest()


class ResumableUploader:
    def __init__(self, client: FleetcastClient, part_bytes: int = 16 * 1024 * 1024, attempts: int = 8,
                 max_wait_s: float = 30.0, on_retry: Callable[[str], None] | None = None,
                 parallel_parts: int = 4) -> None:
        """`parallel_parts`: S3 parts sent at once on the direct path (each holds one part in memory); a
        bucket takes parts in parallel, and one stream rarely fills a link to it."""
        if parallel_parts < 1:
            raise ValueError(f"parallel_parts must be at least 1, not {parallel_parts}")
        self.c, self.part_bytes, self.on_retry, self.parallel_parts = client, part_bytes, on_retry, parallel_parts
        self.retrying = {"stop": stop_after_attempt(attempts), "retry": retry_if_exception(_transient),
                         "wait": wait_random_exponential(multiplier=0.5, max=max_wait_s), "reraise": True,
                         "before_sleep": self._note}
        self.retries = 0

    def _note(self, state) -> None:  # noqa: ANN001 - tenacity's RetryCallState
        self.retries += 1
        if self.on_retry:
            self.on_retry(f"{type(state.outcome.exception()).__name__}: {state.outcome.exception()}; retrying")

    def _retry(self, fn: Callable[[], object]) -> object:
        for attempt in Retrying(**self.retrying):
            with attempt:
                return fn()
        raise AssertionError("unreachable")

    # tus through the API
    def tus(self, area: str, path: Path, sha: str, on_progress: Callable[[int], None] | None = None,
            **topics: str) -> UploadOutcome:
        size = path.stat().st_size
        meta = {"filename": path.name, "sha256": sha, **{f"{k}_topic": v for k, v in topics.items() if v}}
        header = ",".join(f"{k} {base64.b64encode(v.encode()).decode()}" for k, v in meta.items())

        def create() -> httpx.Response:
            return self.c._check(self.c.http.post(f"/v1/areas/{area}/uploads", headers={
                **TUS, "Upload-Length": str(size), "Upload-Metadata": header}), ok=(201,))

        t0 = time.perf_counter()
        created = self._retry(create)
        location = created.headers["Location"]
        offset = start = int(created.headers.get("Upload-Offset", "0"))
        parts = 0
        while offset < size:
            offset = self._retry(lambda o=offset: self._patch(location, path, o, size, on_progress))
            parts += 1
        if on_progress:
            on_progress(size)
        sent = time.perf_counter() - t0
        up = self.wait_verified(location)
        return UploadOutcome(up["log_id"], up["id"], "tus", start, parts, self.retries, sent)

    def _patch(self, location: str, path: Path, offset: int, size: int,
               on_progress: Callable[[int], None] | None) -> int:
        # After a failure the service may hold more or less than we think: ask, and send from there.
        head = self.c._check(self.c.http.head(location, headers=TUS), ok=(200,))
        offset = int(head.headers["Upload-Offset"])
        if offset >= size:
            return offset
        n = min(self.part_bytes, size - offset)

        def body():  # noqa: ANN202 - a generator of the part's bytes
            with open(path, "rb") as fh:
                fh.seek(offset)
                left = n
                while left > 0:
                    block = fh.read(min(SEND_BYTES, left))
                    if not block:
                        raise ClientError(f"{path} shrank while it was being uploaded")
                    left -= len(block)
                    yield block
                    if on_progress:
                        on_progress(offset + n - left)

        resp = self.c._check(self.c.http.patch(location, content=body(), headers={
            **TUS, "Upload-Offset": str(offset), "Content-Type": "application/offset+octet-stream",
            "Content-Length": str(n)}), ok=(204,))
        return int(resp.headers["Upload-Offset"])

    # Straight to the bucket
    def direct(self, area: str, path: Path, sha: str, on_progress: Callable[[int], None] | None = None,
               **topics: str) -> UploadOutcome:
        size = path.stat().st_size
        body = {"size_bytes": size, "sha256": sha, "filename": path.name,
                **{f"{k}_topic": v for k, v in topics.items() if v}}
        t0 = time.perf_counter()
        up = self._retry(lambda: self.c.post(f"/v1/areas/{area}/uploads/direct", body))
        location = f"/v1/areas/{area}/uploads/{up['id']}"
        if up["state"] != "open":
            return UploadOutcome(self.wait_verified(location)["log_id"], up["id"], "s3_multipart", size, 0)
        count, part = up["part_count"], up["part_bytes"]
        listing = self._retry(lambda: self.c.get(f"{location}/parts", params={"first": 1, "count": 1}))
        stored = {p["number"]: p["size"] for p in listing["stored"]}
        start = sum(stored.values())
        done, parts, lock = start, 0, threading.Lock()

        def send(bucket: httpx.Client, number: int, url: str, length: int) -> None:
            nonlocal done, parts
            self._retry(lambda: self._put_part(bucket, url, path, (number - 1) * part, length))
            with lock:
                parts += 1
                done += length
                if on_progress:
                    on_progress(done)

        # presigned: no API key goes to the bucket; a connection per part in flight
        limits = httpx.Limits(max_connections=self.parallel_parts)
        with httpx.Client(timeout=self.c.http.timeout, limits=limits) as bucket, \
                ThreadPoolExecutor(self.parallel_parts, thread_name_prefix="part") as pool:
            for first in range(1, count + 1, 100):
                batch = self._retry(lambda f=first: self.c.get(f"{location}/parts", params={"first": f, "count": 100}))
                todo = [(int(n), url, min(part, size - (int(n) - 1) * part)) for n, url in batch["urls"].items()]
                futures = [pool.submit(send, bucket, n, url, ln) for n, url, ln in todo if stored.get(n) != ln]
                for future in futures:
                    future.result()  # the first part that failed past its retries ends the run; a new run resumes
        self._retry(lambda: self.c.post(f"{location}/complete"))
        sent = time.perf_counter() - t0
        up = self.wait_verified(location)
        return UploadOutcome(up["log_id"], up["id"], "s3_multipart", start, parts, self.retries, sent)

    def _put_part(self, bucket: httpx.Client, url: str, path: Path, offset: int, length: int) -> None:
        with open(path, "rb") as fh:
            fh.seek(offset)
            data = fh.read(length)  # one part in memory at a time: S3 wants its length and bytes up front
        resp = bucket.put(url, content=data)
        if resp.status_code != 200:
            raise ClientError(f"PUT part → {resp.status_code}: {resp.text[:200]}", status=resp.status_code)

    def wait_verified(self, location: str, timeout_s: float = 3600.0) -> dict:
        """The worker reads the whole file back and checks its sha256; a multi-GB file takes a while."""
        deadline = time.monotonic() + timeout_s
        while True:
            up = self._retry(lambda: self.c.get(location))
            if up["state"] == "completed":
                return up
            if up["state"] == "failed":
                raise ClientError(f"upload {up['id']} failed: {up['reason']}", upload=up["id"])
            if time.monotonic() > deadline:
                raise ClientError(f"upload {up['id']} is still {up['state']} after {timeout_s:g} s", upload=up["id"])
            time.sleep(0.5)
