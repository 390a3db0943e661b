"""Streaming log uploads: the body goes to a spool file chunk by chunk while its sha256 is computed;
nothing is recorded until the whole file is stored, so a dropped upload leaves no row behind."""

from __future__ import annotations

import asyncio
import hashlib
import os
import threading
from collections.abc import AsyncIterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from api.errors import ApiError
from api.services.ingest_limit import Limiter
from storage.temp_files import owned_tempfile, upload_spool_dir

# Chunks arrive at up to 256 KiB; hashing and writing them a batch at a time costs one thread hop
# per batch instead of one per chunk, and keeps the event loop free for other requests.
BATCH_BYTES = 4 * 1024 * 1024
# Hashing and writing bodies is most of the API's CPU while uploads stream. It runs on threads of its
# own at a lower CPU priority, so status reads, which use the process's other threads, are scheduled
# first; a starved upload only reads its socket more slowly, and TCP slows its client. Nice 10, not
# 19: a writer descheduled while it holds the GIL stalls the whole process until it runs again, and
# at 19 that wait grows to hundreds of milliseconds on a busy machine.
SPOOL_THREADS = 4
SPOOL_NICE = 10


def _lower_priority() -> None:
    try:  # Linux: a thread is a task, and its nice value is its own; never raised above the process's
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, max(SPOOL_NICE, os.getpriority(os.PRIO_PROCESS, tid)))
    except (AttributeError, OSError):  # elsewhere the writers keep the process's priority
        pass


_writers = ThreadPoolExecutor(SPOOL_THREADS, thread_name_prefix="fleetcast-spool", initializer=_lower_priority)


async def _write(fh, digest, chunks: list[bytes]) -> None:  # noqa: ANN001 - a raw file, a hashlib object
    future = asyncio.wrap_future(_writers.submit(_write_batch, fh, digest, chunks))
    cancelled = False
    while True:
        try:
            await asyncio.shield(future)
            break
        except asyncio.CancelledError:
            # The writer still holds our file: closing it now could hand its descriptor to another
            # file mid-write. Wait for the batch, then let the cancellation through.
            if future.done():
                break
            cancelled = True
    if cancelled:
        raise asyncio.CancelledError


async def spool_upload(stream: AsyncIterator[bytes], home: Path, max_bytes: int,
                       limiter: Limiter | None = None) -> tuple[Path, str, int]:
    """Write the stream to a spool file; returns (path, sha256, size). Raises 413 past `max_bytes`.
    At most one batch (BATCH_BYTES plus a chunk) is held in memory. With a limiter, each chunk waits
    for its share of the process's ingest budget before the next one is read."""
    fd, name = owned_tempfile(upload_spool_dir(home), "up-")
    path = Path(name)
    digest = hashlib.sha256()
    size = 0
    batch: list[bytes] = []
    pending = 0
    try:
        with os.fdopen(fd, "wb", buffering=0) as fh:
            async for chunk in stream:
                size += len(chunk)
                if size > max_bytes:
                    raise ApiError(413, "too_large", f"upload exceeds the maximum of {max_bytes} bytes")
                if limiter is not None:
                    await limiter.take(len(chunk))
                batch.append(chunk)
                pending += len(chunk)
                if pending >= BATCH_BYTES:
                    await _write(fh, digest, batch)
                    batch, pending = [], 0
            if batch:
                await _write(fh, digest, batch)
        if size == 0:
            raise ApiError(400, "empty_body", "the request body must hold the MCAP log file")
    except BaseException:
        path.unlink(missing_ok=True)
        raise
    return path, digest.hexdigest(), size


def _write_batch(fh, digest, chunks: list[bytes]) -> None:  # noqa: ANN001 - a raw file, a hashlib object
    for chunk in chunks:
        digest.update(chunk)  # hashlib releases the GIL for large buffers
    fh.writelines(chunks)
